// Test-only: the PyTorch oracles' fixture files (tests/oracle/*.py): records
//   tensor <name> <rows> <cols>
//   <rows*cols values, row-major>
// read into double matrices by name. When the file is missing (a test binary started by hand,
// outside CTest's fixture), the oracle script is run first. Without torch the read fails, and the
// oracle tests fail with it; they never skip.
//
// Example:
//   static const OracleFixture fixture(PATH, PYTHON, SCRIPT);
//   ASSERT_TRUE(fixture.error().empty()) << fixture.error();
//   const MatrixD& x = fixture.At("x");
#ifndef CADP_CORE_NN_ORACLE_FIXTURE_H_
#define CADP_CORE_NN_ORACLE_FIXTURE_H_

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "core/nn/tensor.h"

namespace cadp::nn {

class OracleFixture {
 public:
  OracleFixture(const std::string& path, const std::string& python, const std::string& script) {
    if (!std::ifstream(path).good()) {
      const std::string cmd = python + " " + script + " --out " + path;
      if (std::system(cmd.c_str()) != 0) {
        error_ = "the PyTorch oracle failed (is python3-torch installed?): " + cmd;
        return;
      }
    }
    std::ifstream in(path);
    std::string header, values;
    while (std::getline(in, header) && std::getline(in, values)) {
      std::istringstream h(header), v(values);
      std::string word, name;
      Index rows = 0, cols = 0;
      h >> word >> name >> rows >> cols;
      MatrixD m(rows, cols);
      for (Index k = 0; k < m.size(); ++k) v >> m.data()[k];
      if (word != "tensor" || !v) {
        error_ = "malformed fixture record " + header;
        return;
      }
      tensors_[name] = m;
    }
    if (tensors_.empty()) error_ = "no tensors in " + path;
  }

  const std::string& error() const { return error_; }
  bool Has(const std::string& name) const { return tensors_.count(name) > 0; }
  // The tensor, or an empty matrix when there is none (a size check then fails).
  const MatrixD& At(const std::string& name) const {
    static const MatrixD empty;
    auto it = tensors_.find(name);
    return it == tensors_.end() ? empty : it->second;
  }

 private:
  std::string error_;
  std::map<std::string, MatrixD> tensors_;
};

// max |got - want| relative to want's largest magnitude (1e30 for a shape mismatch).
inline double RelativeError(const MatrixD& got, const MatrixD& want) {
  if (got.rows() != want.rows() || got.cols() != want.cols()) return 1e30;
  if (want.size() == 0) return 0;
  const double scale = std::max(want.cwiseAbs().maxCoeff(), 1e-300);
  return (got - want).cwiseAbs().maxCoeff() / scale;
}

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_ORACLE_FIXTURE_H_
