#include "core/agents/agent_network.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "core/agents/policy.h"
#include "core/nn/gradcheck.h"
#include "core/nn/ops.h"

namespace cadp {
namespace {

using nn::Index;
using nn::MatrixD;
using nn::MatrixF;

AgentConfig Cadp(AdvicePath path, int hidden = 64, int heads = 4, int embed = 32) {
  AgentConfig c;
  c.kind = AgentKind::kCadp;
  c.advice_path = path;
  c.hidden_dim = hidden;
  c.attention_heads = heads;
  c.attention_embed_dim = embed;
  return c;
}

std::vector<std::string> Names(AgentNetwork<float>& net) {
  std::vector<std::string> out;
  for (const auto& p : net.NamedParameters()) out.push_back(p.name);
  return out;
}

int64_t Count(AgentNetwork<float>& net) {
  int64_t n = 0;
  for (const auto& p : net.NamedParameters()) n += p.param->value.size();
  return n;
}

TEST(AgentNetworkTest, CadpHeadHasTheAuthorsNamesAndSizes) {
  Rng rng(1);
  // 5m_vs_6m: 5 agents, 12 actions, obs 55 -> input 72 (cadp-reference section 1.6).
  AgentNetwork<float> net(Cadp(AdvicePath::kHead), 5, 12, 55, &rng);
  EXPECT_EQ(net.layout().input_size, 72);
  const std::vector<std::string> expected = {
      "fc1.weight",           "fc1.bias",          "rnn.weight_ih",
      "rnn.weight_hh",        "rnn.bias_ih",       "rnn.bias_hh",
      "att.toqueries.weight", "att.tokeys.weight", "att.tovalues.weight",
      "fc2.weight",           "fc2.bias",          "fc_inter.0.weight",
      "fc_inter.0.bias",      "fc_last.0.weight",  "fc_last.0.bias",
      "fc_last.2.weight",     "fc_last.2.bias"};
  EXPECT_EQ(Names(net), expected);
  EXPECT_EQ(Count(net), 78732);
}

TEST(AgentNetworkTest, RnnAgentIsPymarls) {
  Rng rng(1);
  AgentConfig c;
  c.kind = AgentKind::kRnn;
  AgentNetwork<float> net(c, 5, 12, 55, &rng);
  const std::vector<std::string> expected = {"fc1.weight",    "fc1.bias",    "rnn.weight_ih",
                                             "rnn.weight_hh", "rnn.bias_ih", "rnn.bias_hh",
                                             "fc2.weight",    "fc2.bias"};
  EXPECT_EQ(Names(net), expected);
  EXPECT_EQ(Count(net), 72 * 64 + 64 + 2 * (192 * 64 + 192) + 64 * 12 + 12);
}

TEST(AgentNetworkTest, RecurrentPathFeedsTheAdviceToTheGru) {
  Rng rng(1);
  AgentNetwork<float> net(Cadp(AdvicePath::kRecurrent), 5, 12, 55, &rng);
  for (const auto& p : net.NamedParameters()) {
    if (p.name == "rnn.weight_ih") {
      EXPECT_EQ(p.param->shape, (std::vector<int64_t>{192, 128}));
    }
    EXPECT_NE(p.name, "fc_inter.0.weight");
  }
}

TEST(AgentNetworkTest, InputsAreObsLastActionAndId) {
  AgentConfig c = Cadp(AdvicePath::kHead);
  const AgentInputLayout l = MakeAgentInputLayout(c, 2, 3, 2);
  EpisodeBatch b;
  b.batch_size = 1;
  b.max_t = 1;
  b.n_agents = 2;
  b.obs_size = 2;
  b.state_size = 1;
  b.n_actions = 3;
  b.Resize();
  for (size_t k = 0; k < b.obs.size(); ++k) b.obs[k] = static_cast<float>(k + 1);
  b.actions = {2, 1};
  MatrixF x;
  BuildAgentInputs(l, b, &x);
  ASSERT_EQ(x.rows(), 4);
  ASSERT_EQ(x.cols(), 7);
  MatrixF want(4, 7);
  want << 1, 2, 0, 0, 0, 1, 0,  //
      3, 4, 0, 0, 0, 0, 1,      //
      5, 6, 0, 0, 1, 1, 0,      //
      7, 8, 0, 1, 0, 0, 1;
  EXPECT_EQ(x, want);
}

// The unrolled forward over T steps equals T single steps carrying the hidden state.
TEST(AgentNetworkTest, UnrollEqualsStepByStep) {
  for (AdvicePath path : {AdvicePath::kHead, AdvicePath::kRecurrent}) {
    Rng rng(3);
    const int N = 3, A = 4, O = 5, E = 2, steps = 4;
    AgentNetwork<double> net(Cadp(path, 8, 2, 4), N, A, O, &rng);
    const Index in = net.layout().input_size, rows = static_cast<Index>(E) * N;
    MatrixD x = nn::RandomMatrix(steps * rows, in, &rng);
    for (ExecutionMode mode : {ExecutionMode::kCentralized, ExecutionMode::kDecentralized}) {
      nn::Tape<double> tape;
      auto all =
          net.Forward(tape, tape.Input(x), tape.Input(MatrixD::Zero(rows, 8)), steps, E, mode);
      MatrixD h = MatrixD::Zero(rows, 8);
      for (int t = 0; t < steps; ++t) {
        nn::Tape<double> step_tape;
        auto one = net.Forward(step_tape, step_tape.Input(x.middleRows(t * rows, rows)),
                               step_tape.Input(h), 1, E, mode);
        EXPECT_LT((one.q.value() - all.q.value().middleRows(t * rows, rows)).cwiseAbs().maxCoeff(),
                  1e-12);
        h = one.hidden.value();
      }
    }
  }
}

// Finite differences through the whole agent (both paths, both modes): Q and the confidence.
TEST(AgentNetworkTest, GradientsMatchFiniteDifferences) {
  for (AdvicePath path : {AdvicePath::kHead, AdvicePath::kRecurrent}) {
    for (ExecutionMode mode : {ExecutionMode::kCentralized, ExecutionMode::kDecentralized}) {
      Rng rng(5);
      const int N = 3, A = 3, O = 2, E = 2, steps = 3, H = 4;
      AgentNetwork<double> net(Cadp(path, H, 2, 3), N, A, O, &rng);
      const Index rows = static_cast<Index>(E) * N;
      MatrixD x = nn::RandomMatrix(steps * rows, net.layout().input_size, &rng);
      MatrixD h0 = nn::RandomMatrix(rows, H, &rng);
      auto params = net.NamedParameters();
      auto r = nn::CheckGradients(
          [&](nn::Tape<double>& tape, const std::vector<nn::Var<double>>& in) {
            auto out = net.Forward(tape, in[0], in[1], steps, E, mode);
            nn::Var<double> q = nn::Reshape(out.q, 1, out.q.value().size());
            if (!out.confidence.valid()) return q;
            return nn::ConcatCols<double>(
                {q, nn::Reshape(out.confidence, 1, out.confidence.value().size())});
          },
          {x, h0}, params);
      EXPECT_LT(r.max_error, 1e-6) << r.where;
    }
  }
}

// Decentralization is real: perturbing agent j's observations over a whole episode leaves agent
// i's decentralized Q-values bit-identical and changes its centralized ones.
AgentConfig CadpMappo(bool recurrent, int hidden = 64) {
  AgentConfig c = Cadp(AdvicePath::kHead, hidden);
  c.architecture = AgentArchitecture::kMappo;
  c.recurrent = recurrent;
  return c;
}

TEST(AgentNetworkTest, MappoActorsHaveOnPolicysAndTheAuthorsNames) {
  Rng rng(1);
  AgentConfig plain = CadpMappo(/*recurrent=*/true);
  plain.kind = AgentKind::kRnn;
  AgentNetwork<float> rmappo(plain, 5, 12, 55, &rng);
  const std::vector<std::string> base = {
      "base.feature_norm.weight", "base.feature_norm.bias", "base.mlp.fc1.0.weight",
      "base.mlp.fc1.0.bias",      "base.mlp.fc1.2.weight",  "base.mlp.fc1.2.bias",
      "base.mlp.fc2.0.0.weight",  "base.mlp.fc2.0.0.bias",  "base.mlp.fc2.0.2.weight",
      "base.mlp.fc2.0.2.bias"};
  const std::vector<std::string> rnn = {"rnn.rnn.weight_ih_l0", "rnn.rnn.weight_hh_l0",
                                        "rnn.rnn.bias_ih_l0",   "rnn.rnn.bias_hh_l0",
                                        "rnn.norm.weight",      "rnn.norm.bias"};
  const std::vector<std::string> act = {"act.action_out.linear.weight",
                                        "act.action_out.linear.bias"};
  const std::vector<std::string> advice = {"att.toqueries.weight", "att.tokeys.weight",
                                           "att.tovalues.weight",  "fc1.weight",
                                           "fc1.bias",             "fc2.weight",
                                           "fc2.bias"};
  auto join = [](std::initializer_list<std::vector<std::string>> parts) {
    std::vector<std::string> out;
    for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
    return out;
  };
  EXPECT_EQ(Names(rmappo), join({base, rnn, act}));
  // Input 72 (obs 55, last action 12, id 5): 2*72 + (72*64+64) + 2*64 + (64*64+64) + 2*64
  // + 2*(3*64*64 + 3*64) + 2*64 + (64*12+12).
  EXPECT_EQ(Count(rmappo), 144 + 4672 + 128 + 4160 + 128 + 24960 + 128 + 780);
  AgentNetwork<float> cadp_mlp(CadpMappo(/*recurrent=*/false), 5, 12, 55, &rng);
  EXPECT_EQ(Names(cadp_mlp), join({base, advice, act}));
  // The head: orthogonal with on-policy's gain 0.01 and a zero bias.
  auto params = cadp_mlp.NamedParameters();
  const auto& head = params[params.size() - 2].param->value;
  const MatrixF gram = head * head.transpose();  // [12, 12]: rows orthonormal * gain^2
  EXPECT_NEAR(gram(0, 0), 1e-4, 1e-6);
  EXPECT_NEAR(gram(0, 1), 0.0, 1e-6);
  EXPECT_EQ(params.back().param->value.cwiseAbs().maxCoeff(), 0.0f);
}

TEST(DecentralizationTest, PerturbingAgentJLeavesAgentIsDecentralizedQBitIdentical) {
  const int N = 4, A = 5, O = 6, steps = 10, H = 16;
  for (AgentConfig config : {Cadp(AdvicePath::kHead, H, 2, 8), Cadp(AdvicePath::kRecurrent, H, 2, 8),
                             CadpMappo(true, H), CadpMappo(false, H)}) {
    Rng rng(11);
    const int i = 1, j = 3;
    if (config.architecture == AgentArchitecture::kMappo) {
      config.attention_heads = 2;
      config.attention_embed_dim = 8;
    }
    AgentNetwork<float> net(config, N, A, O, &rng);
    EpisodeBatch b;
    b.batch_size = 1;
    b.max_t = steps - 1;
    b.n_agents = N;
    b.obs_size = O;
    b.state_size = 1;
    b.n_actions = A;
    b.Resize();
    for (auto& v : b.obs) v = static_cast<float>(rng.Uniform(-1, 1));
    for (auto& a : b.actions) a = static_cast<int32_t>(rng.UniformInt(A));
    EpisodeBatch perturbed = b;
    for (int t = 0; t < steps; ++t) {
      for (int f = 0; f < O; ++f) perturbed.obs[(t * N + j) * O + f] += 0.5f + 0.1f * f;
    }
    auto q_of = [&](const EpisodeBatch& batch, ExecutionMode mode) {
      MatrixF x;
      BuildAgentInputs(net.layout(), batch, &x);
      nn::Tape<float> tape;
      return MatrixF(
          net.Forward(tape, tape.Input(x), tape.Input(MatrixF::Zero(N, H)), steps, 1, mode)
              .q.value());
    };
    for (ExecutionMode mode : {ExecutionMode::kDecentralized, ExecutionMode::kCentralized}) {
      const MatrixF q0 = q_of(b, mode), q1 = q_of(perturbed, mode);
      bool identical = true, changed = false;
      for (int t = 0; t < steps; ++t) {
        for (int a = 0; a < A; ++a) {
          identical = identical && q0(t * N + i, a) == q1(t * N + i, a);
          changed = changed || q0(t * N + i, a) != q1(t * N + i, a);
        }
      }
      if (mode == ExecutionMode::kDecentralized) {
        EXPECT_TRUE(identical) << "decentralized Q of agent " << i << " depends on agent " << j;
      } else {
        EXPECT_TRUE(changed) << "centralized Q of agent " << i << " ignores agent " << j;
      }
    }
    // The acting Policy, stepped through the episode, agrees.
    auto policy = Policy::FromNetwork(net);
    for (ExecutionMode mode : {ExecutionMode::kDecentralized, ExecutionMode::kCentralized}) {
      std::vector<float> h0(N * H, 0.0f), h1(N * H, 0.0f), q0(N * A), q1(N * A);
      bool identical = true, changed = false;
      for (int t = 0; t < steps; ++t) {
        std::vector<int32_t> last(N, -1);
        if (t > 0) {
          for (int k = 0; k < N; ++k) last[k] = b.actions[(t - 1) * N + k];
        }
        ASSERT_TRUE(policy
                        ->Step(mode, absl::MakeConstSpan(b.obs.data() + t * N * O, N * O), last, h0,
                               absl::MakeSpan(h0), absl::MakeSpan(q0), {})
                        .ok());
        ASSERT_TRUE(policy
                        ->Step(mode, absl::MakeConstSpan(perturbed.obs.data() + t * N * O, N * O),
                               last, h1, absl::MakeSpan(h1), absl::MakeSpan(q1), {})
                        .ok());
        for (int a = 0; a < A; ++a) {
          identical = identical && q0[i * A + a] == q1[i * A + a];
          changed = changed || q0[i * A + a] != q1[i * A + a];
        }
      }
      if (mode == ExecutionMode::kDecentralized) {
        EXPECT_TRUE(identical);
      } else {
        EXPECT_TRUE(changed);
      }
    }
  }
}

TEST(AgentNetworkTest, ValidationNamesTheField) {
  AgentConfig c = Cadp(AdvicePath::kHead);
  c.attention_heads = 0;
  auto s = ValidateAgentConfig(c, 3, 4, 5);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("attention_heads"), std::string::npos);
  EXPECT_FALSE(ValidateAgentConfig(Cadp(AdvicePath::kHead), 0, 4, 5).ok());
}

}  // namespace
}  // namespace cadp
