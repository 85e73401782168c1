// A learner-shaped composite on tiny sizes: the CADP agent's centralized forward over time-major
// rows, a QMIX-style mixer with per-row hypernetwork weights (BatchMatMul), a double-Q TD target
// from a gradient-free target pass, the pruning loss on the confidences, masks, then clipping and
// Adam. Checks the whole loss's gradient by finite differences, so the ops compose as issue 5's
// learner will compose them.
#include <gtest/gtest.h>

#include "core/nn/gradcheck.h"
#include "core/nn/layers.h"
#include "core/nn/optim.h"

namespace cadp::nn {
namespace {

constexpr Index kB = 2, kN = 3, kT = 3, kObs = 4, kA = 3, kH = 4, kHeads = 2, kE = 2, kS = 5,
                kEmbed = 3;
constexpr Index kR = kB * kN;  // rows per time step

struct Agent {
  explicit Agent(Rng* rng)
      : fc1(kObs, kH, true, rng),
        rnn(kH, kH, rng),
        att(kObs, kHeads, kE, rng),
        fc2(kHeads * kE, kH, true, rng),
        fc_inter(2 * kH, kH, true, rng),
        fc_last(kH, kA, true, rng) {}
  Linear<double> fc1;
  GRUCell<double> rnn;
  MultiHeadSelfAttention<double> att;
  Linear<double> fc2, fc_inter, fc_last;

  void AppendParameters(ParameterList<double>* out) {
    fc1.AppendParameters("fc1", out);
    rnn.AppendParameters("rnn", out);
    att.AppendParameters("att", out);
    fc2.AppendParameters("fc2", out);
    fc_inter.AppendParameters("fc_inter", out);
    fc_last.AppendParameters("fc_last", out);
  }
  // x [T*B*N, obs] time-major -> Q [T*B*N, A] and the confidences.
  std::pair<Var<double>, Var<double>> Forward(Tape<double>& tape, Var<double> x) {
    Var<double> e = Relu(fc1.Forward(tape, x));
    Var<double> h = rnn.Unroll(tape, e, tape.Input(MatrixD::Zero(kR, kH)), kT);
    auto advice = att.Forward(tape, x, kN);
    Var<double> m = Relu(fc2.Forward(tape, advice.z));
    Var<double> u = Relu(fc_inter.Forward(tape, ConcatCols<double>({h, m})));
    return {fc_last.Forward(tape, u), advice.confidence};
  }
};

struct Mixer {
  explicit Mixer(Rng* rng)
      : hyper_w1(kS, kN * kEmbed, true, rng),
        hyper_b1(kS, kEmbed, true, rng),
        hyper_w2(kS, kEmbed, true, rng),
        v(kS, 1, true, rng) {}
  Linear<double> hyper_w1, hyper_b1, hyper_w2, v;
  void AppendParameters(ParameterList<double>* out) {
    hyper_w1.AppendParameters("hyper_w_1", out);
    hyper_b1.AppendParameters("hyper_b_1", out);
    hyper_w2.AppendParameters("hyper_w_final", out);
    v.AppendParameters("V", out);
  }
  // q [G, N] (G = steps x episodes), state [G, S] -> Q_tot [G, 1].
  Var<double> Forward(Tape<double>& tape, Var<double> q, Var<double> state) {
    const Index g = q.rows();
    Var<double> w1 = Reshape(Abs(hyper_w1.Forward(tape, state)), g * kN, kEmbed);
    Var<double> hidden = Elu(Add(BatchMatMul(q, w1, g), hyper_b1.Forward(tape, state)));
    Var<double> w2 = Reshape(Abs(hyper_w2.Forward(tape, state)), g * kEmbed, 1);
    return Add(BatchMatMul(hidden, w2, g), v.Forward(tape, state));
  }
};

TEST(CompositeTest, LearnerShapedLossGradients) {
  Rng rng(1);
  Agent agent(&rng), target_agent(&rng);
  Mixer mixer(&rng), target_mixer(&rng);
  ParameterList<double> params, target_params;
  agent.AppendParameters(&params);
  mixer.AppendParameters(&params);
  target_agent.AppendParameters(&target_params);
  target_mixer.AppendParameters(&target_params);
  ASSERT_TRUE(CopyParameterValues(params, target_params).ok());

  const MatrixD obs = RandomMatrix(kT * kR, kObs, &rng);
  const MatrixD state = RandomMatrix(kT * kB, kS, &rng);
  MatrixD avail = MatrixD::Ones(kT * kR, kA);
  avail(0, 2) = avail(4, 0) = avail(9, 1) = 0;
  std::vector<int> actions(kT * kR);
  for (Index r = 0; r < kT * kR; ++r) actions[r] = avail(r, 0) != 0 ? 0 : 1;
  const MatrixD reward = RandomMatrix((kT - 1) * kB, 1, &rng);
  MatrixD mask = MatrixD::Ones((kT - 1) * kB, 1);
  mask(3, 0) = 0;  // episode 1 ended after its first step
  const Index transitions = (kT - 1) * kR;

  // The target pass: no gradients, its own tape; double-Q actions from the online values.
  Tape<double> target_tape;
  target_tape.set_grad_enabled(false);
  Var<double> target_q = target_agent.Forward(target_tape, target_tape.Input(obs)).first;

  auto loss_fn = [&](Tape<double>& tape, const std::vector<Var<double>>&) {
    auto [q, confidence] = agent.Forward(tape, tape.Input(obs));
    // TD: Q_tot(s_t, u_t) for t < T-1 against r + gamma Q_tot^-(s_{t+1}, argmax_online).
    Var<double> taken =
        GatherCols(SliceRows(q, 0, transitions), {actions.begin(), actions.begin() + transitions});
    Var<double> q_tot = mixer.Forward(tape, Reshape(taken, (kT - 1) * kB, kN),
                                      SliceRows(tape.Input(state), 0, (kT - 1) * kB));
    const MatrixD next_avail = avail.bottomRows(transitions);
    const std::vector<int> next_actions =
        MaskedArgmaxCols(MatrixD(StopGradient(SliceRows(q, kR, transitions)).value()), next_avail);
    Tape<double> mix_tape;
    mix_tape.set_grad_enabled(false);
    Var<double> next_q =
        GatherCols(mix_tape.Input(target_q.value().bottomRows(transitions)), next_actions);
    Var<double> next_tot = target_mixer.Forward(mix_tape, Reshape(next_q, (kT - 1) * kB, kN),
                                                mix_tape.Input(state.bottomRows((kT - 1) * kB)));
    const MatrixD y = reward + 0.99 * next_tot.value();
    Var<double> td = MaskedMean(Square(Sub(q_tot, tape.Input(y))), mask);
    // Pruning: -log(c_ii + 1e-8) per (t, b) block, mean over heads and entries, masked.
    std::vector<int> diagonal(kT * kB * kHeads * kN);
    for (size_t r = 0; r < diagonal.size(); ++r) diagonal[r] = static_cast<int>(r % kN);
    Var<double> c_ii = SliceRows(GatherCols(confidence, diagonal), 0, (kT - 1) * kB * kHeads * kN);
    MatrixD block_mask((kT - 1) * kB * kHeads * kN, 1);
    for (Index r = 0; r < block_mask.rows(); ++r) block_mask(r, 0) = mask(r / (kHeads * kN), 0);
    Var<double> pruning = Scale(MaskedMean(Log(AddScalar(c_ii, 1e-8)), block_mask), -1.0);
    return Add(td, Scale(pruning, 0.5));
  };
  const GradCheckResult r = CheckGradients(loss_fn, {}, params);
  EXPECT_GT(r.checked, 300);
  EXPECT_LT(r.max_error, 1e-6) << r.where;

  // One optimizer step lowers the loss.
  Tape<double> tape;
  const double before = loss_fn(tape, {}).value()(0, 0);
  Adam<double> adam(params, {.lr = 1e-2});
  ZeroGrad(params);
  tape.Reset();
  tape.Backward(loss_fn(tape, {}));
  EXPECT_GT(ClipGradNorm(params, 10.0), 0.0);
  adam.Step();
  tape.Reset();
  EXPECT_LT(loss_fn(tape, {}).value()(0, 0), before);
}

}  // namespace
}  // namespace cadp::nn
