// Test helper: finite-difference gradient checks in double precision.
//
// CheckGradients builds f(inputs) on a fresh tape, reduces it to the scalar L = sum(f * R) with a
// fixed random R (so every output element's gradient is exercised with a distinct weight), and
// compares dL/d(input) from Tape::Backward with central differences (L(x+h) - L(x-h)) / 2h for
// every element of every input. Returns the worst error, relative to max(1, |analytic|,
// |numeric|), with its location, so a test can EXPECT on it.
//
// Example:
//   auto r = CheckGradients([](Tape<double>& t, const std::vector<Var<double>>& in) {
//     return Tanh(in[0]);
//   }, {RandomMatrix(3, 4, &rng)});
//   EXPECT_LT(r.max_error, 1e-7) << r.where;
#ifndef CADP_CORE_NN_GRADCHECK_H_
#define CADP_CORE_NN_GRADCHECK_H_

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/nn/ops.h"
#include "core/nn/parameter.h"
#include "core/util/rng.h"

namespace cadp::nn {

inline MatrixD RandomMatrix(Index rows, Index cols, Rng* rng, double lo = -1.0, double hi = 1.0) {
  MatrixD m(rows, cols);
  for (Index k = 0; k < m.size(); ++k) m.data()[k] = rng->Uniform(lo, hi);
  return m;
}

struct GradCheckResult {
  double max_error = 0.0;
  std::string where;
  int checked = 0;  // number of input elements compared
};

using GradFn = std::function<Var<double>(Tape<double>&, const std::vector<Var<double>>&)>;

// `module_params` (a layer's parameters, used inside fn) are checked as well, after the inputs.
inline GradCheckResult CheckGradients(const GradFn& fn, const std::vector<MatrixD>& inputs,
                                      const ParameterList<double>& module_params = {},
                                      double h = 1e-6, uint64_t seed = 7) {
  std::vector<Parameter<double>> own(inputs.size());
  std::vector<Parameter<double>*> params;
  for (size_t k = 0; k < inputs.size(); ++k) {
    own[k].value = inputs[k];
    own[k].grad = MatrixD::Zero(inputs[k].rows(), inputs[k].cols());
    params.push_back(&own[k]);
  }
  for (const NamedParameter<double>& p : module_params) {
    p.param->grad.setZero(p.param->value.rows(), p.param->value.cols());
    params.push_back(p.param);
  }
  Tape<double> tape;
  MatrixD weights;
  auto loss = [&]() {
    tape.Reset();
    std::vector<Var<double>> vars;
    for (auto& p : own) vars.push_back(tape.Param(&p));
    Var<double> out = fn(tape, vars);
    if (weights.size() == 0) {
      Rng rng(seed);
      weights = RandomMatrix(out.rows(), out.cols(), &rng, 0.5, 1.5);
    }
    return Sum(Mul(out, tape.Input(weights)));
  };
  Var<double> l = loss();
  tape.Backward(l);
  std::vector<MatrixD> analytic;
  for (auto* p : params) analytic.push_back(p->grad);
  GradCheckResult result;
  for (size_t k = 0; k < params.size(); ++k) {
    for (Index e = 0; e < params[k]->value.size(); ++e) {
      double& x = params[k]->value.data()[e];
      const double saved = x;
      x = saved + h;
      const double up = loss().value()(0, 0);
      x = saved - h;
      const double down = loss().value()(0, 0);
      x = saved;
      const double numeric = (up - down) / (2 * h);
      const double a = analytic[k].data()[e];
      const double err = std::abs(a - numeric) / std::max({1.0, std::abs(a), std::abs(numeric)});
      ++result.checked;
      if (err > result.max_error) {
        result.max_error = err;
        result.where =
            absl::StrCat("input ", k, " element ", e, ": analytic ", a, " numeric ", numeric);
      }
    }
  }
  return result;
}

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_GRADCHECK_H_
