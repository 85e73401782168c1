// The PyTorch oracle: tests/oracle/nn_oracle.py (Debian's python3-torch, float64) writes fixed
// inputs, weights, outputs and gradients; the double instantiation must match them to 1e-9
// relative and the float32 path to 1e-4. Without torch these tests fail; they never skip.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "core/nn/layers.h"
#include "core/nn/ops.h"
#include "core/nn/optim.h"
#include "core/util/logging.h"

#ifndef CADP_NN_ORACLE_FIXTURE
#error "CADP_NN_ORACLE_FIXTURE must name the fixture file"
#endif

namespace cadp::nn {
namespace {

struct Fixtures {
  std::string error;
  std::map<std::string, MatrixD> tensors;
};

Fixtures Load() {
  Fixtures f;
  const std::string path = CADP_NN_ORACLE_FIXTURE;
  if (!std::ifstream(path).good()) {
    // Run outside CTest's fixture (the binary started by hand): make the file now.
    const std::string cmd =
        std::string(CADP_NN_ORACLE_PYTHON) + " " + CADP_NN_ORACLE_SCRIPT + " --out " + path;
    if (std::system(cmd.c_str()) != 0) {
      f.error = "the PyTorch oracle failed (is python3-torch installed?): " + cmd;
      return f;
    }
  }
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("tensor ", 0) != 0) continue;
    std::istringstream header(line.substr(7));
    std::string name;
    Index rows = 0, cols = 0;
    header >> name >> rows >> cols;
    MatrixD m(rows, cols);
    std::string values;
    std::getline(in, values);
    std::istringstream vs(values);
    for (Index k = 0; k < m.size(); ++k) {
      if (!(vs >> m.data()[k])) {
        f.error = "truncated fixture " + name + " in " + path;
        return f;
      }
    }
    f.tensors[name] = m;
  }
  if (f.tensors.empty()) f.error = "no tensors in " + path;
  return f;
}

const Fixtures& Get() {
  static const Fixtures* fixtures = new Fixtures(Load());
  return *fixtures;
}

const MatrixD& At(absl::string_view name) {
  const auto& t = Get().tensors;
  auto it = t.find(std::string(name));
  CADP_CHECK(it != t.end()) << "fixture has no tensor " << name;
  return it->second;
}

template <typename T>
Matrix<T> As(absl::string_view name) {
  return At(name).cast<T>();
}

// max |got - want| / max |want|: the error relative to the tensor's scale.
template <typename T>
double RelativeError(const Matrix<T>& got, const MatrixD& want) {
  if (got.rows() != want.rows() || got.cols() != want.cols()) return 1e300;
  const double scale = std::max(want.cwiseAbs().maxCoeff(), 1e-300);
  return (got.template cast<double>() - want).cwiseAbs().maxCoeff() / scale;
}

#define EXPECT_CLOSE(got, name, tol) EXPECT_LT(RelativeError<T>((got), At(name)), (tol)) << (name)

template <typename T>
class OracleTest : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(Get().error.empty()) << Get().error; }
  // 1e-9 for the double path, 1e-4 for float32.
  static constexpr double kTol = sizeof(T) == 8 ? 1e-9 : 1e-4;
};

using Scalars = ::testing::Types<double, float>;
TYPED_TEST_SUITE(OracleTest, Scalars);

// A leaf parameter holding a fixture input, so its gradient can be read back.
template <typename T>
Parameter<T> Leaf(absl::string_view name) {
  Parameter<T> p(At(name).rows(), At(name).cols(), {At(name).rows(), At(name).cols()});
  p.value = As<T>(name);
  return p;
}

template <typename T>
Var<T> WeightedSum(Tape<T>& tape, Var<T> out, absl::string_view r) {
  return Sum(Mul(out, tape.Input(As<T>(r))));
}

TYPED_TEST(OracleTest, Linear) {
  using T = TypeParam;
  Rng rng(1);
  Linear<T> fc(7, 4, true, &rng);
  fc.weight().value = As<T>("linear.weight");
  fc.bias().value = As<T>("linear.bias");
  Parameter<T> x = Leaf<T>("linear.x");
  Tape<T> tape;
  Var<T> y = fc.Forward(tape, tape.Param(&x));
  tape.Backward(WeightedSum(tape, y, "linear.r"));
  EXPECT_CLOSE(y.value(), "linear.y", this->kTol);
  EXPECT_CLOSE(x.grad, "linear.dx", this->kTol);
  EXPECT_CLOSE(fc.weight().grad, "linear.dweight", this->kTol);
  EXPECT_CLOSE(fc.bias().grad, "linear.dbias", this->kTol);
}

// The 10-step GRUCell case, run either through the fused unroll or step by step.
template <typename T>
struct GruCase {
  Rng rng{2};
  GRUCell<T> cell{6, 5, &rng};
  ParameterList<T> params = cell.NamedParameters("");
  Parameter<T> x = Leaf<T>("gru.x");
  Parameter<T> h0 = Leaf<T>("gru.h0");
  Tape<T> tape;

  GruCase() {
    for (const auto& p : params) p.param->value = As<T>("gru." + p.name);
  }
  void BackwardAndCheck(Var<T> hs, double tol) {
    tape.Backward(WeightedSum(tape, hs, "gru.r"));
    EXPECT_CLOSE(hs.value(), "gru.hs", tol);
    EXPECT_CLOSE(x.grad, "gru.dx", tol);
    EXPECT_CLOSE(h0.grad, "gru.dh0", tol);
    for (const auto& p : params) EXPECT_CLOSE(p.param->grad, "gru.d" + p.name, tol);
  }
};

TYPED_TEST(OracleTest, GRUCellTenStepUnroll) {
  using T = TypeParam;
  GruCase<T> c;
  c.BackwardAndCheck(c.cell.Unroll(c.tape, c.tape.Param(&c.x), c.tape.Param(&c.h0), 10),
                     this->kTol);
}

TYPED_TEST(OracleTest, GRUCellStepByStep) {
  using T = TypeParam;
  GruCase<T> c;
  Var<T> xv = c.tape.Param(&c.x);
  Var<T> h = c.tape.Param(&c.h0);
  std::vector<Var<T>> outs;
  for (Index t = 0; t < 10; ++t) {
    h = c.cell.Forward(c.tape, SliceRows(xv, t * 3, 3), h);
    outs.push_back(h);
  }
  c.BackwardAndCheck(ConcatRows(outs), this->kTol);
}

TYPED_TEST(OracleTest, MultiHeadSelfAttention) {
  using T = TypeParam;
  Rng rng(4);
  MultiHeadSelfAttention<T> att(9, 4, 8, &rng);
  auto params = att.NamedParameters("");
  for (const auto& p : params) p.param->value = As<T>("att." + p.name);
  Parameter<T> x = Leaf<T>("att.x");
  Tape<T> tape;
  auto out = att.Forward(tape, tape.Param(&x), 5);
  tape.Backward(
      Add(WeightedSum(tape, out.z, "att.rz"), WeightedSum(tape, out.confidence, "att.rc")));
  EXPECT_CLOSE(out.z.value(), "att.z", this->kTol);
  EXPECT_CLOSE(out.confidence.value(), "att.confidence", this->kTol);
  EXPECT_CLOSE(x.grad, "att.dx", this->kTol);
  for (const auto& p : params) EXPECT_CLOSE(p.param->grad, "att.d" + p.name, this->kTol);
}

TYPED_TEST(OracleTest, LayerNorm) {
  using T = TypeParam;
  LayerNorm<T> ln(6);
  ln.weight().value = As<T>("ln.weight");
  ln.bias().value = As<T>("ln.bias");
  Parameter<T> x = Leaf<T>("ln.x");
  Tape<T> tape;
  Var<T> y = ln.Forward(tape, tape.Param(&x));
  tape.Backward(WeightedSum(tape, y, "ln.r"));
  EXPECT_CLOSE(y.value(), "ln.y", this->kTol);
  EXPECT_CLOSE(x.grad, "ln.dx", this->kTol);
  EXPECT_CLOSE(ln.weight().grad, "ln.dweight", this->kTol);
  EXPECT_CLOSE(ln.bias().grad, "ln.dbias", this->kTol);
}

template <typename T>
void RunOptimizer(absl::string_view name, Optimizer<T>* opt, Parameter<T>* p, double tol) {
  for (int step = 0; step < 3; ++step) {
    p->grad = As<T>(std::string(name) + ".g" + std::to_string(step));
    opt->Step();
  }
  EXPECT_LT(RelativeError<T>(p->value, At(std::string(name) + ".p3")), tol) << name;
}

TYPED_TEST(OracleTest, AdamThreeSteps) {
  using T = TypeParam;
  Parameter<T> p = Leaf<T>("adam.p0");
  Adam<T> adam({{"p", &p}}, {.lr = 0.01, .beta1 = 0.9, .beta2 = 0.999, .eps = 1e-8});
  RunOptimizer<T>("adam", &adam, &p, this->kTol);
}

TYPED_TEST(OracleTest, RmsPropThreeSteps) {
  using T = TypeParam;
  Parameter<T> p = Leaf<T>("rmsprop.p0");
  RmsProp<T> rms({{"p", &p}}, {.lr = 0.01, .alpha = 0.99, .eps = 1e-5});
  RunOptimizer<T>("rmsprop", &rms, &p, this->kTol);
}

}  // namespace
}  // namespace cadp::nn
