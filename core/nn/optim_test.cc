// Optimizers against scalar reference loops of PyTorch's documented update rules, clipping,
// target copies, and optimizer state round trips.
#include "core/nn/optim.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/nn/gradcheck.h"

namespace cadp::nn {
namespace {

struct Fixture {
  Parameter<double> a{2, 3, {2, 3}};
  Parameter<double> b{1, 3, {3}};
  ParameterList<double> list() { return {{"a", &a}, {"b", &b}}; }
};

void SetGrads(Fixture* f, Rng* rng) {
  f->a.grad = RandomMatrix(2, 3, rng);
  f->b.grad = RandomMatrix(1, 3, rng);
}

TEST(AdamTest, MatchesTheReferenceRule) {
  Rng rng(1);
  Fixture f;
  f.a.value = RandomMatrix(2, 3, &rng);
  f.b.value = RandomMatrix(1, 3, &rng);
  const AdamOptions o{.lr = 0.01, .beta1 = 0.8, .beta2 = 0.95, .eps = 1e-6, .weight_decay = 0.1};
  Adam<double> adam(f.list(), o);
  // Reference state for every element of a and b.
  std::vector<double> p, m(9, 0.0), v(9, 0.0);
  for (Index k = 0; k < 6; ++k) p.push_back(f.a.value.data()[k]);
  for (Index k = 0; k < 3; ++k) p.push_back(f.b.value.data()[k]);
  for (int step = 1; step <= 4; ++step) {
    SetGrads(&f, &rng);
    for (int k = 0; k < 9; ++k) {
      double g = k < 6 ? f.a.grad.data()[k] : f.b.grad.data()[k - 6];
      g += o.weight_decay * p[k];
      m[k] = o.beta1 * m[k] + (1 - o.beta1) * g;
      v[k] = o.beta2 * v[k] + (1 - o.beta2) * g * g;
      const double mhat = m[k] / (1 - std::pow(o.beta1, step));
      const double denom = std::sqrt(v[k]) / std::sqrt(1 - std::pow(o.beta2, step)) + o.eps;
      p[k] -= o.lr * mhat / denom;
    }
    adam.Step();
    for (int k = 0; k < 9; ++k) {
      const double got = k < 6 ? f.a.value.data()[k] : f.b.value.data()[k - 6];
      EXPECT_NEAR(got, p[k], 1e-14) << "step " << step << " element " << k;
    }
  }
  EXPECT_EQ(adam.step_count(), 4);
}

TEST(RmsPropTest, MatchesTheReferenceRule) {
  Rng rng(2);
  Fixture f;
  f.a.value = RandomMatrix(2, 3, &rng);
  const RmsPropOptions o{.lr = 5e-4, .alpha = 0.99, .eps = 1e-5};
  RmsProp<double> opt(f.list(), o);
  std::vector<double> p(f.a.value.data(), f.a.value.data() + 6), v(6, 0.0);
  for (int step = 1; step <= 3; ++step) {
    SetGrads(&f, &rng);
    for (int k = 0; k < 6; ++k) {
      const double g = f.a.grad.data()[k];
      v[k] = o.alpha * v[k] + (1 - o.alpha) * g * g;
      p[k] -= o.lr * g / (std::sqrt(v[k]) + o.eps);
    }
    opt.Step();
    for (int k = 0; k < 6; ++k) EXPECT_NEAR(f.a.value.data()[k], p[k], 1e-15);
  }
}

TEST(ClipGradNormTest, ReturnsTheNormAndScales) {
  Fixture f;
  f.a.grad.setZero();
  f.a.grad(0, 0) = 3;
  f.b.grad.setZero();
  f.b.grad(0, 2) = 4;
  EXPECT_DOUBLE_EQ(GlobalGradNorm(f.list()), 5.0);
  EXPECT_DOUBLE_EQ(ClipGradNorm(f.list(), 10.0), 5.0);
  EXPECT_EQ(f.a.grad(0, 0), 3.0);  // under the limit: untouched
  EXPECT_DOUBLE_EQ(ClipGradNorm(f.list(), 1.0), 5.0);
  EXPECT_NEAR(f.a.grad(0, 0), 3.0 / (5.0 + 1e-6), 1e-15);
  EXPECT_NEAR(f.b.grad(0, 2), 4.0 / (5.0 + 1e-6), 1e-15);
  ZeroGrad(f.list());
  EXPECT_EQ(GlobalGradNorm(f.list()), 0.0);
}

TEST(CopyParameterValuesTest, CopiesAndRejectsMismatches) {
  Rng rng(3);
  Fixture online, target;
  online.a.value = RandomMatrix(2, 3, &rng);
  online.b.value = RandomMatrix(1, 3, &rng);
  ASSERT_TRUE(CopyParameterValues(online.list(), target.list()).ok());
  EXPECT_EQ(target.a.value, online.a.value);
  EXPECT_EQ(target.b.value, online.b.value);
  ParameterList<double> renamed = {{"a", &target.a}, {"c", &target.b}};
  EXPECT_EQ(CopyParameterValues(online.list(), renamed).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CopyParameterValues(online.list(), {{"a", &target.a}}).code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(OptimizerStateTest, SaveLoadContinuesIdentically) {
  Rng rng(4);
  Fixture f1, f2;
  f1.a.value = RandomMatrix(2, 3, &rng);
  f1.b.value = RandomMatrix(1, 3, &rng);
  Adam<double> adam1(f1.list(), {.lr = 0.01});
  RmsProp<double> rms1(f1.list(), {.lr = 0.01});
  for (int k = 0; k < 3; ++k) {
    SetGrads(&f1, &rng);
    adam1.Step();
    rms1.Step();
  }
  TensorArchive archive;
  SaveParameters(f1.list(), "agent", &archive);
  adam1.SaveState("adam", &archive);
  rms1.SaveState("rms", &archive);
  auto parsed = TensorArchive::Parse(archive.Serialize());
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  ASSERT_TRUE(LoadParameters(*parsed, "agent", f2.list()).ok());
  Adam<double> adam2(f2.list(), {.lr = 0.01});
  RmsProp<double> rms2(f2.list(), {.lr = 0.01});
  ASSERT_TRUE(adam2.LoadState(*parsed, "adam").ok());
  ASSERT_TRUE(rms2.LoadState(*parsed, "rms").ok());
  EXPECT_EQ(adam2.step_count(), 3);
  for (int k = 0; k < 2; ++k) {
    SetGrads(&f1, &rng);
    f2.a.grad = f1.a.grad;
    f2.b.grad = f1.b.grad;
    adam1.Step();
    adam2.Step();
    rms1.Step();
    rms2.Step();
  }
  EXPECT_EQ(f1.a.value, f2.a.value);
  EXPECT_EQ(f1.b.value, f2.b.value);
  // State for other parameters is refused, and nothing changes.
  Parameter<double> other(4, 4, {4, 4});
  Adam<double> wrong({{"a", &other}}, {});
  EXPECT_EQ(wrong.LoadState(*parsed, "adam").code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(wrong.step_count(), 0);
  EXPECT_EQ(adam2.LoadState(*parsed, "missing").code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace cadp::nn
