#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "core/mixers/feedforward.h"
#include "core/mixers/mixer.h"
#include "core/mixers/qmix.h"
#include "core/mixers/qplex.h"
#include "core/mixers/qtran.h"
#include "core/nn/gradcheck.h"
#include "core/nn/ops.h"

namespace cadp {
namespace {

using nn::MatrixD;

EnvironmentSpec Spec(int n_agents, int n_actions, int state_size, int unit_dim) {
  EnvironmentSpec s;
  s.n_agents = n_agents;
  s.n_actions = n_actions;
  s.obs_size = 1;
  s.state_size = state_size;
  s.unit_dim = unit_dim;
  return s;
}

std::vector<std::string> Names(Mixer<double>& m) {
  std::vector<std::string> out;
  for (const auto& p : m.NamedParameters()) out.push_back(p.name);
  return out;
}

TEST(MixersTest, QmixHasPymarlsNamesAndSizes) {
  Rng rng(1);
  MixerConfig c;
  // 5m_vs_6m: QMIX mixer parameters 25,377 (cadp-reference section 1.6).
  auto m = MakeMixer<double>(c, Spec(5, 12, 98, 4), &rng);
  ASSERT_TRUE(m.ok());
  const std::vector<std::string> expected = {
      "hyper_w_1.weight", "hyper_w_1.bias", "hyper_w_final.weight", "hyper_w_final.bias",
      "hyper_b_1.weight", "hyper_b_1.bias", "V.0.weight",           "V.0.bias",
      "V.2.weight",       "V.2.bias"};
  EXPECT_EQ(Names(**m), expected);
  int64_t n = 0;
  for (const auto& p : (*m)->NamedParameters()) n += p.param->value.size();
  EXPECT_EQ(n, 25377);
  c.Set("qmix", "hypernet_layers", 2);
  auto m2 = MakeMixer<double>(c, Spec(5, 12, 98, 4), &rng);
  ASSERT_TRUE(m2.ok());
  EXPECT_EQ(Names(**m2)[0], "hyper_w_1.0.weight");
  EXPECT_EQ(Names(**m2)[2], "hyper_w_1.2.weight");
}

TEST(MixersTest, VdnSums) {
  Rng rng(1);
  MixerConfig c;
  c.name = "vdn";
  auto m = MakeMixer<double>(c, Spec(3, 2, 4, 1), &rng);
  ASSERT_TRUE(m.ok());
  nn::Tape<double> tape;
  MatrixD q(2, 3), s = MatrixD::Zero(2, 4);
  q << 1, 2, 3, -1, 0.5, 0.25;
  auto out = (*m)->Forward(tape, {tape.Input(q), tape.Input(s)});
  EXPECT_DOUBLE_EQ(out.q_tot.value()(0, 0), 6);
  EXPECT_DOUBLE_EQ(out.q_tot.value()(1, 0), -0.25);
}

// QMIX is monotonic in every Q_i: dQ_tot/dQ_i >= 0.
TEST(MixersTest, QmixIsMonotonic) {
  Rng rng(2);
  MixerConfig c;
  auto m = MakeMixer<double>(c, Spec(3, 2, 6, 1), &rng);
  ASSERT_TRUE(m.ok());
  MatrixD q = nn::RandomMatrix(20, 3, &rng, -5, 5), s = nn::RandomMatrix(20, 6, &rng);
  nn::Tape<double> tape;
  nn::Parameter<double> qp(20, 3, {20, 3});
  qp.value = q;
  auto out = (*m)->Forward(tape, {tape.Param(&qp), tape.Input(s)});
  tape.Backward(nn::Sum(out.q_tot));
  EXPECT_GE(qp.grad.minCoeff(), 0.0);
}

void CheckMixerGradients(const MixerConfig& c, const EnvironmentSpec& spec) {
  Rng rng(3);
  auto m = MakeMixer<double>(c, spec, &rng);
  ASSERT_TRUE(m.ok()) << m.status();
  const int R = 5, N = spec.n_agents, A = spec.n_actions;
  MatrixD q = nn::RandomMatrix(R, N, &rng), s = nn::RandomMatrix(R, spec.state_size, &rng);
  MatrixD onehot = MatrixD::Zero(R, N * A), maxq(R, N);
  for (int r = 0; r < R; ++r) {
    for (int i = 0; i < N; ++i) {
      onehot(r, i * A + static_cast<int>(rng.UniformInt(A))) = 1;
      maxq(r, i) = q(r, i) + rng.Uniform(0, 1);
    }
  }
  // QPLEX's advantage term holds stop_grad(Q_i' - maxQ_i'), which finite differences of Q and of
  // the w_i(s) parameters would see; there only the lambda (si_weight) parameters are checked
  // here, and the PyTorch oracle (tests/oracle) checks every gradient with the same detach.
  const bool qplex = (*m)->needs_actions();
  nn::ParameterList<double> params;
  for (const auto& p : (*m)->NamedParameters()) {
    if (!qplex || p.name.find("si_weight") != std::string::npos) params.push_back(p);
  }
  std::vector<MatrixD> inputs;
  if (!qplex) inputs.push_back(q);
  auto result = nn::CheckGradients(
      [&](nn::Tape<double>& tape, const std::vector<nn::Var<double>>& in) {
        MixerInput<double> mi{qplex ? tape.Input(q) : in[0], tape.Input(s), &onehot, &maxq};
        auto out = (*m)->Forward(tape, mi);
        std::vector<nn::Var<double>> rows = {out.q_tot};
        for (const auto& loss : out.losses) rows.push_back(loss.value);
        return rows.size() == 1 ? out.q_tot : nn::ConcatRows<double>(rows);
      },
      inputs, params);
  EXPECT_GT(result.checked, 0);
  EXPECT_LT(result.max_error, 1e-6) << result.where;
}

TEST(MixersTest, QmixGradientsMatchFiniteDifferences) {
  MixerConfig c;
  c.Set("qmix", "embed_dim", 4);
  CheckMixerGradients(c, Spec(3, 2, 5, 1));
  c.Set("qmix", "hypernet_layers", 2).Set("qmix", "hypernet_embed", 6);
  CheckMixerGradients(c, Spec(3, 2, 5, 1));
}

TEST(MixersTest, QplexGradientsMatchFiniteDifferences) {
  MixerConfig c;
  c.name = "qplex";
  c.Set("qplex", "embed_dim", 4)
      .Set("qplex", "attention_embed", 5)
      .Set("qplex", "attention_heads", 2)
      .Set("qplex", "adv_hypernet_embed", 4)
      .Set("qplex", "num_kernel", 2);
  CheckMixerGradients(c, Spec(3, 2, 8, 2));
  c.Set("qplex", "weighted_head", true).Set("qplex", "adv_hypernet_layers", 2);
  CheckMixerGradients(c, Spec(3, 2, 8, 2));
  c.Set("qplex", "weights", "general").Set("qplex", "adv_hypernet_layers", 3);
  CheckMixerGradients(c, Spec(3, 2, 8, 2));
}

int64_t ParameterCount(nn::Module<double>& m) {
  int64_t n = 0;
  for (const auto& p : m.NamedParameters()) n += p.param->value.size();
  return n;
}

// Weighted QMIX's central mixer: wqmix's QMixerCentralFF names, its declared size, and no
// monotonicity constraint (a gradient with respect to some Q_i is negative somewhere).
TEST(MixersTest, FeedForwardMixerHasWqmixsNamesSizesAndGradients) {
  Rng rng(4);
  const EnvironmentSpec spec = Spec(3, 2, 5, 1);
  FeedForwardMixer<double> m(/*embed_dim=*/6, spec, &rng);
  std::vector<std::string> names;
  for (const auto& p : m.NamedParameters()) names.push_back(p.name);
  const std::vector<std::string> expected = {
      "net.0.weight", "net.0.bias", "net.2.weight", "net.2.bias", "net.4.weight", "net.4.bias",
      "net.6.weight", "net.6.bias", "V.0.weight",   "V.0.bias",   "V.2.weight",   "V.2.bias"};
  EXPECT_EQ(names, expected);
  EXPECT_EQ(ParameterCount(m), FeedForwardMixer<double>::ParameterCount(6, spec));
  EXPECT_EQ(m.NamedParameters()[0].param->value.cols(), 5 + 3);  // [s; q_1..q_N]
  const MatrixD q = nn::RandomMatrix(20, 3, &rng, -5, 5), s = nn::RandomMatrix(20, 5, &rng);
  auto result = nn::CheckGradients(
      [&](nn::Tape<double>& tape, const std::vector<nn::Var<double>>& in) {
        return m.Forward(tape, {in[0], tape.Input(s)}).q_tot;
      },
      {q}, m.NamedParameters());
  EXPECT_GT(result.checked, 0);
  EXPECT_LT(result.max_error, 1e-6) << result.where;
  nn::Tape<double> tape;
  nn::Parameter<double> qp(20, 3, {20, 3});
  qp.value = q;
  tape.Backward(nn::Sum(m.Forward(tape, {tape.Param(&qp), tape.Input(s)}).q_tot));
  EXPECT_LT(qp.grad.minCoeff(), 0.0) << "no negative dQ*/dQ_i: is it constrained?";
}

// QTRAN's joint network: PyMARL's QTranBase names and sizes (small and big), gradients with
// respect to the hidden states (L_td trains the agents through them) and every parameter, and the
// sum over agents (permuting the agents leaves Q_jt unchanged).
TEST(MixersTest, QtranJointNetworkHasPymarlsNamesSizesAndGradients) {
  Rng rng(5);
  const EnvironmentSpec spec = Spec(3, 4, 5, 1);
  const int R = 4, N = 3, A = 4, H = 6;
  for (bool big : {false, true}) {
    QtranJointNetwork<double> m(/*embed_dim=*/7, big, H, spec, &rng);
    std::vector<std::string> names;
    for (const auto& p : m.NamedParameters()) names.push_back(p.name);
    std::vector<std::string> expected = {"Q.0.weight", "Q.0.bias",   "Q.2.weight",
                                         "Q.2.bias",   "Q.4.weight", "Q.4.bias"};
    if (big) expected.insert(expected.end(), {"Q.6.weight", "Q.6.bias"});
    for (const char* n :
         {"V.0.weight", "V.0.bias", "V.2.weight", "V.2.bias", "V.4.weight", "V.4.bias"}) {
      expected.push_back(n);
    }
    if (big) expected.insert(expected.end(), {"V.6.weight", "V.6.bias"});
    for (const char* n : {"action_encoding.0.weight", "action_encoding.0.bias",
                          "action_encoding.2.weight", "action_encoding.2.bias"}) {
      expected.push_back(n);
    }
    EXPECT_EQ(names, expected) << "big " << big;
    EXPECT_EQ(ParameterCount(m), QtranJointNetwork<double>::ParameterCount(7, big, H, spec));
    const MatrixD s = nn::RandomMatrix(R, 5, &rng), h = nn::RandomMatrix(R * N, H, &rng);
    MatrixD onehot = MatrixD::Zero(R * N, A);
    for (int r = 0; r < R * N; ++r) onehot(r, static_cast<int>(rng.UniformInt(A))) = 1;
    auto result = nn::CheckGradients(
        [&](nn::Tape<double>& tape, const std::vector<nn::Var<double>>& in) {
          return nn::ConcatRows<double>(
              {m.JointQ(tape, tape.Input(s), in[0], &onehot), m.V(tape, tape.Input(s))});
        },
        {h}, m.NamedParameters());
    EXPECT_GT(result.checked, 0);
    EXPECT_LT(result.max_error, 1e-6) << result.where;
    // Agents 0 and 2 swapped in every transition.
    MatrixD h_swapped = h, onehot_swapped = onehot;
    for (int r = 0; r < R; ++r) {
      h_swapped.row(r * N) = h.row(r * N + 2);
      h_swapped.row(r * N + 2) = h.row(r * N);
      onehot_swapped.row(r * N) = onehot.row(r * N + 2);
      onehot_swapped.row(r * N + 2) = onehot.row(r * N);
    }
    nn::Tape<double> tape;
    const MatrixD q = m.JointQ(tape, tape.Input(s), tape.Input(h), &onehot).value();
    const MatrixD q_swapped =
        m.JointQ(tape, tape.Input(s), tape.Input(h_swapped), &onehot_swapped).value();
    EXPECT_LT((q - q_swapped).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(MixersTest, QplexNeedsUnitDim) {
  Rng rng(1);
  MixerConfig c;
  c.name = "qplex";
  auto m = MakeMixer<double>(c, Spec(3, 2, 8, 0), &rng);
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace cadp
