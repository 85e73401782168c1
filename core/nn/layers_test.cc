// Layers: gradient checks (double) for every layer's inputs and parameters, PyTorch naming, and
// the properties the learner relies on (unroll == stepping, tape reuse without reallocation).
#include "core/nn/layers.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/nn/gradcheck.h"

namespace cadp::nn {
namespace {

using In = std::vector<Var<double>>;
constexpr double kTol = 1e-7;

std::vector<std::string> Names(const ParameterList<double>& params) {
  std::vector<std::string> names;
  for (const auto& p : params) names.push_back(p.name);
  return names;
}

TEST(LinearTest, NamesShapesAndInit) {
  Rng rng(1);
  Linear<double> fc1(72, 64, true, &rng);
  auto params = fc1.NamedParameters("fc1");
  ASSERT_EQ(Names(params), (std::vector<std::string>{"fc1.weight", "fc1.bias"}));
  EXPECT_EQ(params[0].param->shape, (std::vector<int64_t>{64, 72}));
  EXPECT_EQ(params[1].param->shape, (std::vector<int64_t>{64}));
  const double bound = 1 / std::sqrt(72.0);
  EXPECT_LE(fc1.weight().value.cwiseAbs().maxCoeff(), bound);
  EXPECT_GT(fc1.weight().value.cwiseAbs().maxCoeff(), 0.9 * bound);
  Linear<double> nobias(4, 3, false, &rng);
  EXPECT_EQ(Names(nobias.NamedParameters("q")), (std::vector<std::string>{"q.weight"}));
}

TEST(LinearTest, Gradients) {
  Rng rng(2);
  Linear<double> fc(3, 4, true, &rng);
  const GradCheckResult r =
      CheckGradients([&](Tape<double>& tape, const In& x) { return Tanh(fc.Forward(tape, x[0])); },
                     {RandomMatrix(5, 3, &rng)}, fc.NamedParameters());
  EXPECT_EQ(r.checked, 5 * 3 + 4 * 3 + 4);
  EXPECT_LT(r.max_error, kTol) << r.where;
}

// h' of PyTorch's GRUCell, written out per element as the documentation states it.
MatrixD ReferenceGruStep(GRUCell<double>& cell, const MatrixD& x, const MatrixD& h) {
  const Index hidden = cell.hidden_size();
  const MatrixD gi = x * cell.weight_ih().value.transpose();
  const MatrixD gh = h * cell.weight_hh().value.transpose();
  MatrixD out(h.rows(), hidden);
  auto sig = [](double v) { return 1 / (1 + std::exp(-v)); };
  for (Index r = 0; r < h.rows(); ++r) {
    for (Index j = 0; j < hidden; ++j) {
      const double* bi = cell.bias_ih().value.data();
      const double* bh = cell.bias_hh().value.data();
      const double rg = sig(gi(r, j) + bi[j] + gh(r, j) + bh[j]);
      const double zg =
          sig(gi(r, hidden + j) + bi[hidden + j] + gh(r, hidden + j) + bh[hidden + j]);
      const double ng = std::tanh(gi(r, 2 * hidden + j) + bi[2 * hidden + j] +
                                  rg * (gh(r, 2 * hidden + j) + bh[2 * hidden + j]));
      out(r, j) = (1 - zg) * ng + zg * h(r, j);
    }
  }
  return out;
}

TEST(GRUCellTest, NamesAndShapes) {
  Rng rng(3);
  GRUCell<double> rnn(5, 4, &rng);
  auto params = rnn.NamedParameters("rnn");
  ASSERT_EQ(Names(params), (std::vector<std::string>{"rnn.weight_ih", "rnn.weight_hh",
                                                     "rnn.bias_ih", "rnn.bias_hh"}));
  EXPECT_EQ(params[0].param->shape, (std::vector<int64_t>{12, 5}));
  EXPECT_EQ(params[1].param->shape, (std::vector<int64_t>{12, 4}));
  EXPECT_EQ(params[3].param->shape, (std::vector<int64_t>{12}));
}

TEST(GRUCellTest, StepMatchesTheFormula) {
  Rng rng(4);
  GRUCell<double> rnn(5, 4, &rng);
  const MatrixD x = RandomMatrix(3, 5, &rng), h = RandomMatrix(3, 4, &rng);
  Tape<double> tape;
  Var<double> out = rnn.Forward(tape, tape.Input(x), tape.Input(h));
  EXPECT_LT((out.value() - ReferenceGruStep(rnn, x, h)).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(GRUCellTest, UnrollMatchesStepping) {
  Rng rng(5);
  const Index rows = 3, steps = 4;
  GRUCell<double> rnn(5, 4, &rng);
  const MatrixD x = RandomMatrix(steps * rows, 5, &rng), h0 = RandomMatrix(rows, 4, &rng);
  Tape<double> tape;
  Var<double> all = rnn.Unroll(tape, tape.Input(x), tape.Input(h0), steps);
  MatrixD h = h0;
  for (Index t = 0; t < steps; ++t) {
    h = ReferenceGruStep(rnn, x.middleRows(t * rows, rows), h);
    EXPECT_LT((all.value().middleRows(t * rows, rows) - h).cwiseAbs().maxCoeff(), 1e-14);
  }
}

TEST(GRUCellTest, StepGradients) {
  Rng rng(6);
  GRUCell<double> rnn(3, 4, &rng);
  const GradCheckResult r =
      CheckGradients([&](Tape<double>& tape, const In& v) { return rnn.Forward(tape, v[0], v[1]); },
                     {RandomMatrix(2, 3, &rng), RandomMatrix(2, 4, &rng)}, rnn.NamedParameters());
  EXPECT_LT(r.max_error, kTol) << r.where;
}

TEST(GRUCellTest, UnrollGradients) {
  Rng rng(7);
  GRUCell<double> rnn(3, 4, &rng);
  const GradCheckResult r = CheckGradients(
      [&](Tape<double>& tape, const In& v) { return rnn.Unroll(tape, v[0], v[1], 5); },
      {RandomMatrix(5 * 2, 3, &rng, -2, 2), RandomMatrix(2, 4, &rng)}, rnn.NamedParameters());
  EXPECT_LT(r.max_error, kTol) << r.where;
}

TEST(MultiHeadSelfAttentionTest, NamesShapesAndOutputs) {
  Rng rng(8);
  MultiHeadSelfAttention<double> att(6, 2, 3, &rng);
  auto params = att.NamedParameters("att");
  ASSERT_EQ(Names(params), (std::vector<std::string>{"att.toqueries.weight", "att.tokeys.weight",
                                                     "att.tovalues.weight"}));
  EXPECT_EQ(params[0].param->shape, (std::vector<int64_t>{6, 6}));
  const Index group = 3, groups = 2;
  const MatrixD x = RandomMatrix(groups * group, 6, &rng);
  Tape<double> tape;
  auto out = att.Forward(tape, tape.Input(x), group);
  ASSERT_EQ(out.confidence.rows(), groups * 2 * group);
  ASSERT_EQ(out.confidence.cols(), group);
  for (Index r = 0; r < out.confidence.rows(); ++r) {
    EXPECT_NEAR(out.confidence.value().row(r).sum(), 1.0, 1e-14);
  }
  EXPECT_LT(
      (out.values.value() - x * att.tovalues().weight().value.transpose()).cwiseAbs().maxCoeff(),
      1e-14);
  // Groups do not see each other: changing group 1's inputs leaves group 0's messages alone.
  MatrixD x2 = x;
  x2.middleRows(group, group).setRandom();
  Tape<double> tape2;
  auto out2 = att.Forward(tape2, tape2.Input(x2), group);
  EXPECT_EQ(out.z.value().topRows(group), out2.z.value().topRows(group));
  EXPECT_NE(out.z.value().bottomRows(group), out2.z.value().bottomRows(group));
}

TEST(MultiHeadSelfAttentionTest, Gradients) {
  Rng rng(9);
  MultiHeadSelfAttention<double> att(4, 2, 3, &rng);
  const GradCheckResult r = CheckGradients(
      [&](Tape<double>& tape, const In& v) {
        auto out = att.Forward(tape, v[0], 3);
        // Both outputs feed the loss, as in the learner (TD through z, pruning through c).
        return ConcatRows<double>({Reshape(out.z, 6 * 6 / 3, 3), Log(out.confidence)});
      },
      {RandomMatrix(2 * 3, 4, &rng, -2, 2)}, att.NamedParameters());
  EXPECT_LT(r.max_error, kTol) << r.where;
}

TEST(MultiHeadSelfAttentionTest, MaskedGradients) {
  Rng rng(10);
  MultiHeadSelfAttention<double> att(4, 2, 3, &rng);
  MatrixD mask(6, 1);
  mask << 1, 0, 1, 1, 1, 0;
  const GradCheckResult r = CheckGradients(
      [&](Tape<double>& tape, const In& v) { return att.Forward(tape, v[0], 3, &mask).z; },
      {RandomMatrix(2 * 3, 4, &rng, -2, 2)}, att.NamedParameters());
  EXPECT_LT(r.max_error, kTol) << r.where;
  Tape<double> tape;
  auto out = att.Forward(tape, tape.Input(RandomMatrix(6, 4, &rng)), 3, &mask);
  for (Index h = 0; h < 2; ++h) {
    for (Index i = 0; i < 3; ++i) {
      const double c = out.confidence.value()((0 * 2 + h) * 3 + i, 1);
      if (i == 1) {
        EXPECT_GT(c, 0.0);  // a masked agent still attends to itself
      } else {
        EXPECT_EQ(c, 0.0);
      }
    }
  }
}

TEST(LayerNormTest, NormalizesAndGradients) {
  Rng rng(11);
  LayerNorm<double> ln(5);
  InitUniform(&ln.weight(), 1.0, &rng);
  InitUniform(&ln.bias(), 1.0, &rng);
  EXPECT_EQ(Names(ln.NamedParameters("norm")),
            (std::vector<std::string>{"norm.weight", "norm.bias"}));
  const GradCheckResult r =
      CheckGradients([&](Tape<double>& tape, const In& v) { return ln.Forward(tape, v[0]); },
                     {RandomMatrix(4, 5, &rng, -3, 3)}, ln.NamedParameters());
  EXPECT_LT(r.max_error, kTol) << r.where;
  LayerNorm<double> plain(5);
  Tape<double> tape;
  Var<double> y = plain.Forward(tape, tape.Input(RandomMatrix(3, 5, &rng, -3, 3)));
  for (Index row = 0; row < 3; ++row) {
    EXPECT_NEAR(y.value().row(row).mean(), 0.0, 1e-12);
    EXPECT_NEAR(y.value().row(row).squaredNorm() / 5, 1.0, 1e-4);
  }
}

TEST(InitTest, OrthogonalWithGain) {
  Rng rng(12);
  for (auto [rows, cols] : {std::pair<Index, Index>{6, 4}, {4, 6}, {5, 5}}) {
    Parameter<double> p(rows, cols, {rows, cols});
    InitOrthogonal(&p, std::sqrt(2.0), &rng);
    const MatrixD gram = rows >= cols ? MatrixD(p.value.transpose() * p.value)
                                      : MatrixD(p.value * p.value.transpose());
    const Index k = std::min(rows, cols);
    EXPECT_LT((gram - 2.0 * MatrixD::Identity(k, k)).cwiseAbs().maxCoeff(), 1e-12);
  }
  Parameter<double> a(3, 3, {3, 3}), b(3, 3, {3, 3});
  Rng r1(5), r2(5);
  InitOrthogonal(&a, 1.0, &r1);
  InitOrthogonal(&b, 1.0, &r2);
  EXPECT_EQ(a.value, b.value);  // deterministic for a seed
}

// A second pass of the same shapes reuses every buffer: same nodes, same data pointers.
TEST(TapeTest, ReuseDoesNotReallocate) {
  Rng rng(13);
  Linear<float> fc1(6, 8, true, &rng);
  GRUCell<float> rnn(8, 8, &rng);
  MultiHeadSelfAttention<float> att(6, 2, 4, &rng);
  auto params = fc1.NamedParameters("fc1");
  rnn.AppendParameters("rnn", &params);
  att.AppendParameters("att", &params);
  const MatrixF x = RandomMatrix(3 * 2 * 4, 6, &rng).cast<float>();  // 3 steps x 2 envs x 4 agents
  const MatrixF h0 = MatrixF::Zero(8, 8);
  Tape<float> tape;
  std::vector<const float*> first;
  MatrixF first_loss;
  for (int pass = 0; pass < 3; ++pass) {
    tape.Reset();
    Var<float> xv = tape.InputRef(&x);
    Var<float> e = Relu(fc1.Forward(tape, xv));
    Var<float> h = rnn.Unroll(tape, e, tape.InputRef(&h0), 3);
    auto adv = att.Forward(tape, xv, 4);
    Var<float> loss = Add(Mean(Square(h)), Mean(Square(adv.z)));
    for (const auto& p : params) p.param->grad.setZero();
    tape.Backward(loss);
    std::vector<const float*> ptrs;
    for (int id = 0; id < tape.size(); ++id) {
      ptrs.push_back(tape.node(id).value.data());
      ptrs.push_back(tape.node(id).grad.data());
      for (const auto& a : tape.node(id).aux) ptrs.push_back(a.data());
    }
    if (pass == 0) {
      first = ptrs;
      first_loss = loss.value();
    } else {
      EXPECT_EQ(ptrs, first) << "pass " << pass;
      EXPECT_EQ(loss.value(), first_loss);
    }
  }
}

TEST(TapeTest, GradDisabledRecordsNoGradients) {
  Rng rng(14);
  Linear<float> fc(3, 2, true, &rng);
  Tape<float> tape;
  tape.set_grad_enabled(false);
  Var<float> y = fc.Forward(tape, tape.Input(MatrixF::Ones(2, 3)));
  EXPECT_FALSE(tape.requires_grad(y.id()));
  tape.set_grad_enabled(true);
  Var<float> y2 = fc.Forward(tape, tape.Input(MatrixF::Ones(2, 3)));
  EXPECT_TRUE(tape.requires_grad(y2.id()));
  EXPECT_EQ(y.value(), y2.value());
}

}  // namespace
}  // namespace cadp::nn
