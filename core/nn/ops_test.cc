// Finite-difference gradient checks (double) for every op, plus forward-value checks.
#include "core/nn/ops.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/nn/gradcheck.h"

namespace cadp::nn {
namespace {

using In = std::vector<Var<double>>;
constexpr double kTol = 1e-7;

// Values in [lo, hi] with |x| >= gap, away from kinks of relu/abs/max.
MatrixD AwayFromZero(Index rows, Index cols, Rng* rng, double gap = 0.1) {
  MatrixD m = RandomMatrix(rows, cols, rng);
  for (Index k = 0; k < m.size(); ++k) {
    double& x = m.data()[k];
    x = x < 0 ? x - gap : x + gap;
  }
  return m;
}

#define EXPECT_GRADS_OK(fn, ...)                               \
  do {                                                         \
    const GradCheckResult r = CheckGradients(fn, __VA_ARGS__); \
    EXPECT_GT(r.checked, 0);                                   \
    EXPECT_LT(r.max_error, kTol) << r.where;                   \
  } while (false)

TEST(OpsGradTest, MatMulAndMatMulNT) {
  Rng rng(1);
  EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return MatMul(x[0], x[1]); },
                  {RandomMatrix(4, 3, &rng), RandomMatrix(3, 5, &rng)});
  EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return MatMulNT(x[0], x[1]); },
                  {RandomMatrix(4, 3, &rng), RandomMatrix(5, 3, &rng)});
}

TEST(OpsGradTest, LinearWithAndWithoutBias) {
  Rng rng(2);
  EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return LinearOp(x[0], x[1], x[2]); },
                  {RandomMatrix(6, 3, &rng), RandomMatrix(4, 3, &rng), RandomMatrix(1, 4, &rng)});
  EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return LinearOp(x[0], x[1], Var<double>()); },
                  {RandomMatrix(6, 3, &rng), RandomMatrix(4, 3, &rng)});
}

TEST(OpsGradTest, LinearWithFusedRelu) {
  Rng rng(20);
  const MatrixD x = RandomMatrix(6, 3, &rng), w = RandomMatrix(4, 3, &rng);
  const MatrixD b = RandomMatrix(1, 4, &rng);
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& v) { return LinearOp(v[0], v[1], v[2], Activation::kRelu); },
      {x, w, b});
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& v) {
        return LinearOp(v[0], v[1], Var<double>(), Activation::kRelu);
      },
      {x, w});
  Tape<double> tape;
  Var<double> fused = LinearOp(tape.Input(x), tape.Input(w), tape.Input(b), Activation::kRelu);
  Var<double> plain = Relu(LinearOp(tape.Input(x), tape.Input(w), tape.Input(b)));
  EXPECT_EQ(fused.value(), plain.value());
  // Tall inputs take the row-blocked path (blocks of 2048 rows with the epilogue per block).
  const MatrixD tall = RandomMatrix(5000, 3, &rng);
  Var<double> tall_fused =
      LinearOp(tape.Input(tall), tape.Input(w), tape.Input(b), Activation::kRelu);
  const MatrixD expect = ((tall * w.transpose()).rowwise() + b.row(0)).cwiseMax(0.0);
  EXPECT_LT((tall_fused.value() - expect).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(OpsGradTest, BatchMatMul) {
  Rng rng(3);
  EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return BatchMatMul(x[0], x[1], 3); },
                  {RandomMatrix(3 * 2, 4, &rng), RandomMatrix(3 * 4, 5, &rng)});
}

TEST(OpsGradTest, BatchMatMulMatchesBlockProducts) {
  Rng rng(4);
  Tape<double> tape;
  MatrixD a = RandomMatrix(2 * 1, 3, &rng), b = RandomMatrix(2 * 3, 2, &rng);
  Var<double> c = BatchMatMul(tape.Input(a), tape.Input(b), 2);
  for (Index g = 0; g < 2; ++g) {
    MatrixD expect = a.middleRows(g, 1) * b.middleRows(g * 3, 3);
    EXPECT_LT((c.value().middleRows(g, 1) - expect).cwiseAbs().maxCoeff(), 1e-15);
  }
}

TEST(OpsGradTest, BroadcastingArithmetic) {
  Rng rng(5);
  const MatrixD a = RandomMatrix(4, 3, &rng);
  for (const MatrixD& b : {RandomMatrix(4, 3, &rng), RandomMatrix(1, 3, &rng),
                           RandomMatrix(4, 1, &rng), RandomMatrix(1, 1, &rng)}) {
    EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return Add(x[0], x[1]); }, {a, b});
    EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return Sub(x[0], x[1]); }, {a, b});
    EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return Mul(x[0], x[1]); }, {a, b});
    const MatrixD positive = (b.array().abs() + 0.5).matrix();
    EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return Div(x[0], x[1]); }, {a, positive});
    EXPECT_GRADS_OK([b](Tape<double>&, const In& x) { return MulConst(x[0], b); }, {a});
    EXPECT_GRADS_OK([b](Tape<double>&, const In& x) { return MaskedSum(x[0], b); }, {a});
    EXPECT_GRADS_OK([b](Tape<double>&, const In& x) { return MaskedMean(x[0], b); }, {a});
  }
}

TEST(OpsGradTest, SameInputTwice) {
  Rng rng(6);
  EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return Mul(x[0], x[0]); },
                  {RandomMatrix(3, 3, &rng)});
  EXPECT_GRADS_OK([](Tape<double>&, const In& x) { return Add(Tanh(x[0]), Exp(x[0])); },
                  {RandomMatrix(3, 3, &rng)});
}

TEST(OpsGradTest, Unary) {
  Rng rng(7);
  const MatrixD x = AwayFromZero(5, 4, &rng);
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Relu(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Elu(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Tanh(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Sigmoid(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Abs(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Exp(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Square(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Affine(v[0], -1.5, 0.25); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Log(v[0]); },
                  {RandomMatrix(5, 4, &rng, 0.2, 2.0)});
}

TEST(OpsGradTest, StopGradientBlocksTheGradient) {
  Rng rng(8);
  Parameter<double> p(2, 2, {2, 2});
  p.value = RandomMatrix(2, 2, &rng);
  Tape<double> tape;
  Var<double> x = tape.Param(&p);
  Var<double> loss = Sum(Add(Square(x), StopGradient(Square(x))));
  tape.Backward(loss);
  EXPECT_LT((p.grad - 2 * p.value).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_DOUBLE_EQ(loss.value()(0, 0), 2 * p.value.squaredNorm());
}

TEST(OpsGradTest, SoftmaxLogSoftmaxLayerNorm) {
  Rng rng(9);
  const MatrixD x = RandomMatrix(4, 5, &rng, -3, 3);
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Softmax(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return LogSoftmax(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return LayerNormRows(v[0], v[1], v[2], 1e-5); },
                  {x, RandomMatrix(1, 5, &rng), RandomMatrix(1, 5, &rng)});
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& v) {
        return LayerNormRows(v[0], Var<double>(), Var<double>(), 1e-5);
      },
      {x});
  Tape<double> tape;
  Var<double> s = Softmax(tape.Input(x));
  for (Index r = 0; r < 4; ++r) EXPECT_NEAR(s.value().row(r).sum(), 1.0, 1e-15);
  Var<double> ls = LogSoftmax(tape.Input(x));
  EXPECT_LT((ls.value().array().exp() - s.value().array()).abs().maxCoeff(), 1e-15);
}

TEST(OpsGradTest, ShapeOps) {
  Rng rng(10);
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& v) {
        return ConcatCols<double>({v[0], v[1], v[0]});
      },
      {RandomMatrix(3, 2, &rng), RandomMatrix(3, 4, &rng)});
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& v) {
        return ConcatRows<double>({v[0], v[1]});
      },
      {RandomMatrix(2, 3, &rng), RandomMatrix(4, 3, &rng)});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return SliceCols(v[0], 1, 2); },
                  {RandomMatrix(3, 4, &rng)});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return SliceRows(v[0], 1, 2); },
                  {RandomMatrix(4, 3, &rng)});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Reshape(v[0], 6, 2); },
                  {RandomMatrix(3, 4, &rng)});
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& v) {
        return Add(SliceCols(v[0], 0, 2), SliceCols(v[0], 1, 2));  // overlapping slices
      },
      {RandomMatrix(3, 4, &rng)});
}

TEST(OpsGradTest, GatherAndMaskedMax) {
  Rng rng(11);
  const MatrixD x = RandomMatrix(4, 3, &rng);
  const std::vector<int> idx = {2, 0, 1, 1};
  const std::vector<int> rows = {3, 1, 1, 0, 2};
  EXPECT_GRADS_OK([rows](Tape<double>&, const In& v) { return GatherRows(v[0], rows); }, {x});
  EXPECT_GRADS_OK([idx](Tape<double>&, const In& v) { return GatherCols(v[0], idx); }, {x});
  MatrixD avail(4, 3);
  avail << 1, 0, 1, 0, 1, 0, 1, 1, 1, 0, 0, 1;
  EXPECT_GRADS_OK([avail](Tape<double>&, const In& v) { return MaskedMaxCols(v[0], avail); }, {x});
  const std::vector<int> arg = MaskedArgmaxCols(x, avail);
  for (Index r = 0; r < 4; ++r) {
    ASSERT_NE(avail(r, arg[r]), 0.0);
    for (Index c = 0; c < 3; ++c) {
      if (avail(r, c) != 0) {
        EXPECT_GE(x(r, arg[r]), x(r, c));
      }
    }
  }
  // Unavailable columns never win, even when they hold the row maximum.
  MatrixD big = x;
  big(0, 1) = 100;
  EXPECT_NE(MaskedArgmaxCols(big, avail)[0], 1);
}

TEST(OpsGradTest, Reductions) {
  Rng rng(12);
  const MatrixD x = RandomMatrix(3, 4, &rng);
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Sum(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return Mean(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return SumCols(v[0]); }, {x});
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return SumRows(v[0]); }, {x});
  MatrixD mask(3, 1);
  mask << 1, 0, 1;
  Tape<double> tape;
  Var<double> m = MaskedMean(tape.Input(x), mask);
  EXPECT_NEAR(m.value()(0, 0), (x.row(0).sum() + x.row(2).sum()) / 8.0, 1e-15);
}

TEST(OpsGradTest, Losses) {
  Rng rng(13);
  EXPECT_GRADS_OK([](Tape<double>&, const In& v) { return MseLoss(v[0], v[1]); },
                  {RandomMatrix(3, 4, &rng), RandomMatrix(3, 4, &rng)});
  const std::vector<int> target = {1, 0, 3};
  EXPECT_GRADS_OK([target](Tape<double>&, const In& v) { return CrossEntropyOneHot(v[0], target); },
                  {RandomMatrix(3, 4, &rng, -2, 2)});
  // Cross-entropy equals the mean of -log_softmax at the targets.
  Tape<double> tape;
  const MatrixD logits = RandomMatrix(3, 4, &rng);
  Var<double> ce = CrossEntropyOneHot(tape.Input(logits), target);
  Var<double> ls = LogSoftmax(tape.Input(logits));
  double expect = 0;
  for (int r = 0; r < 3; ++r) expect -= ls.value()(r, target[r]) / 3.0;
  EXPECT_NEAR(ce.value()(0, 0), expect, 1e-15);
}

TEST(OpsGradTest, GruRecurrence) {
  Rng rng(14);
  const Index rows = 3, hidden = 4, steps = 3;
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& v) { return GruRecurrence(v[0], v[1], v[2], v[3], 3); },
      {RandomMatrix(steps * rows, 3 * hidden, &rng, -2, 2), RandomMatrix(3 * hidden, hidden, &rng),
       RandomMatrix(1, 3 * hidden, &rng), RandomMatrix(rows, hidden, &rng)});
}

TEST(OpsGradTest, AttentionWeightsAndApply) {
  Rng rng(15);
  const Index group = 3, groups = 2, heads = 2, dim = 4;
  const MatrixD q = RandomMatrix(groups * group, heads * dim, &rng, -2, 2);
  const MatrixD k = RandomMatrix(groups * group, heads * dim, &rng, -2, 2);
  const MatrixD v = RandomMatrix(groups * group, heads * dim, &rng);
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& x) { return AttentionWeights(x[0], x[1], 3, 2, 0.5); }, {q, k});
  MatrixD mask(groups * group, 1);
  mask << 1, 0, 1, 0, 0, 1;
  EXPECT_GRADS_OK(
      [mask](Tape<double>&, const In& x) { return AttentionWeights(x[0], x[1], 3, 2, 0.5, &mask); },
      {q, k});
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& x) { return AttentionApply(Softmax(x[0]), x[1], 3, 2); },
      {RandomMatrix(groups * heads * group, group, &rng), v});
  EXPECT_GRADS_OK(
      [](Tape<double>&, const In& x) {
        return AttentionApply(AttentionWeights(x[0], x[1], 3, 2, 0.5), x[2], 3, 2);
      },
      {q, k, v});
}

// The checker itself must catch a wrong backward: forward scales by 2, backward claims 3.
TEST(OpsGradTest, CheckerDetectsAWrongBackward) {
  Rng rng(18);
  const GradCheckResult r = CheckGradients(
      [](Tape<double>& tape, const In& v) {
        Var<double> y = Scale(v[0], 2.0);
        tape.node(y.id()).s[0] = 3.0;
        return y;
      },
      {RandomMatrix(2, 2, &rng)});
  EXPECT_GT(r.max_error, 0.1);
}

// Head sizes 8, 16, 32 and 64 run compile-time-sized kernels; check each against the generic one.
TEST(OpsGradTest, AttentionFixedHeadSizes) {
  Rng rng(19);
  for (Index dim : {8, 16, 32, 64}) {
    const MatrixD q = RandomMatrix(2 * 3, 2 * dim, &rng, -0.5, 0.5);
    const MatrixD k = RandomMatrix(2 * 3, 2 * dim, &rng, -0.5, 0.5);
    const MatrixD v = RandomMatrix(2 * 3, 2 * dim, &rng);
    EXPECT_GRADS_OK(
        [](Tape<double>&, const In& x) {
          return AttentionApply(AttentionWeights(x[0], x[1], 3, 2, 0.3), x[2], 3, 2);
        },
        {q, k, v});
    EXPECT_GRADS_OK(
        [](Tape<double>&, const In& x) { return Log(AttentionWeights(x[0], x[1], 3, 2, 0.3)); },
        {q, k});
  }
}

TEST(OpsTest, AttentionWeightsMatchAReferenceLoop) {
  Rng rng(16);
  const Index group = 4, groups = 3, heads = 2, dim = 3;
  const MatrixD q = RandomMatrix(groups * group, heads * dim, &rng, -2, 2);
  const MatrixD k = RandomMatrix(groups * group, heads * dim, &rng, -2, 2);
  MatrixD mask = MatrixD::Ones(groups * group, 1);
  mask(1, 0) = 0;
  Tape<double> tape;
  Var<double> c = AttentionWeights(tape.Input(q), tape.Input(k), group, heads, 0.7, &mask);
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      for (Index i = 0; i < group; ++i) {
        std::vector<double> logits(group);
        double total = 0;
        for (Index j = 0; j < group; ++j) {
          double dot = 0;
          for (Index e = 0; e < dim; ++e)
            dot += q(g * group + i, h * dim + e) * k(g * group + j, h * dim + e);
          const bool keep = mask(g * group + j, 0) != 0 || i == j;
          logits[j] = keep ? std::exp(0.7 * dot) : 0.0;
          total += logits[j];
        }
        for (Index j = 0; j < group; ++j) {
          EXPECT_NEAR(c.value()((g * heads + h) * group + i, j), logits[j] / total, 1e-14);
        }
      }
    }
  }
}

TEST(OpsTest, FloatMatchesDouble) {
  Rng rng(17);
  const MatrixD a = RandomMatrix(5, 4, &rng), w = RandomMatrix(3, 4, &rng);
  Tape<double> td;
  Tape<float> tf;
  Var<double> yd = Softmax(Tanh(MatMulNT(td.Input(a), td.Input(w))));
  Var<float> yf = Softmax(Tanh(MatMulNT(tf.Input(a.cast<float>()), tf.Input(w.cast<float>()))));
  EXPECT_LT((yf.value().cast<double>() - yd.value()).cwiseAbs().maxCoeff(), 1e-6);
}

// PPO's clipped surrogate, worked by hand (clip 0.2): ratio 1.5 with A = 1 is clipped to 1.2 (no
// gradient), ratio 0.5 keeps its own term (gradient -ratio A / sum(mask)), a masked row adds
// nothing; with A < 0 the unclipped (pessimistic) term is the minimum and carries the gradient.
TEST(PolicyLossesTest, PpoClipLossByHandAndGradients) {
  Tape<double> tape;
  MatrixD lp(4, 1), old = MatrixD::Zero(4, 1), adv(4, 1), mask(4, 1);
  lp << std::log(1.5), std::log(0.5), 0.3, std::log(1.5);
  adv << 1, 1, 5, -1;
  mask << 1, 1, 0, 1;
  Parameter<double> p(4, 1, {4});
  p.value = lp;
  Var<double> x = tape.Param(&p);
  Var<double> loss = PpoClipLoss(x, old, adv, mask, 0.2);
  EXPECT_NEAR(loss.value()(0, 0), -(1.2 + 0.5 - 1.5) / 3, 1e-12);
  tape.Backward(loss);
  EXPECT_NEAR(p.grad(0, 0), 0.0, 1e-12);
  EXPECT_NEAR(p.grad(1, 0), -0.5 / 3, 1e-12);
  EXPECT_NEAR(p.grad(2, 0), 0.0, 1e-12);
  EXPECT_NEAR(p.grad(3, 0), 1.5 / 3, 1e-12);
  Rng rng(31);
  const MatrixD old_r = RandomMatrix(12, 1, &rng) * 0.3, adv_r = RandomMatrix(12, 1, &rng);
  MatrixD mask_r = MatrixD::Ones(12, 1);
  mask_r(5, 0) = 0;
  EXPECT_GRADS_OK(
      [&](Tape<double>&, const In& v) { return PpoClipLoss(v[0], old_r, adv_r, mask_r, 0.2); },
      {RandomMatrix(12, 1, &rng) * 0.3});
}

// The clipped Huber value loss (clip 0.2, delta 10): a step past the clip takes the clipped
// branch when it is the larger loss (no gradient then), a step inside has one loss, and an error
// past delta is linear (gradient -delta).
TEST(PolicyLossesTest, ClippedValueLossByHandAndGradients) {
  Tape<double> tape;
  MatrixD v(3, 1), old(3, 1), target(3, 1), mask = MatrixD::Ones(3, 1);
  v << 1.0, 0.6, 0.0;
  old << 0.5, 0.5, 0.0;
  target << 2.0, 2.0, 30.0;
  Parameter<double> p(3, 1, {3});
  p.value = v;
  Var<double> x = tape.Param(&p);
  Var<double> loss = ClippedValueLoss(x, old, target, mask, 0.2, 10.0);
  EXPECT_NEAR(loss.value()(0, 0), (1.3 * 1.3 / 2 + 1.4 * 1.4 / 2 + 10 * (30 - 5)) / 3, 1e-12);
  tape.Backward(loss);
  EXPECT_NEAR(p.grad(0, 0), 0.0, 1e-12);
  EXPECT_NEAR(p.grad(1, 0), -1.4 / 3, 1e-12);
  EXPECT_NEAR(p.grad(2, 0), -10.0 / 3, 1e-12);
  Rng rng(32);
  const MatrixD old_r = RandomMatrix(10, 1, &rng), target_r = RandomMatrix(10, 1, &rng) * 4;
  MatrixD mask_r = MatrixD::Ones(10, 1);
  mask_r(2, 0) = 0;
  EXPECT_GRADS_OK(
      [&](Tape<double>&, const In& v) {
        return ClippedValueLoss(v[0], old_r, target_r, mask_r, 0.2, 1.0);
      },
      {RandomMatrix(10, 1, &rng)});
}

}  // namespace
}  // namespace cadp::nn
