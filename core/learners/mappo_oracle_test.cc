// The PyTorch oracle for MAPPO's networks: tests/oracle/mappo_oracle.py (Debian's python3-torch,
// float64) writes fixed weights and inputs, the rMAPPO and CADP-PG actors' logits, hidden states
// and confidences (with and without the GRU, centralized and decentralized), the critic's values,
// and the gradient of a fixed scalar of the outputs for every parameter. The double instantiation
// must match to 1e-9 relative to each tensor's scale, and the float32 acting Policy the network to
// 1e-4. Without torch these tests fail; they never skip.
#include <gtest/gtest.h>

#include <string>

#include "core/agents/agent_network.h"
#include "core/agents/critic_network.h"
#include "core/agents/policy.h"
#include "core/learners/ppo_learner.h"
#include "core/nn/oracle_fixture.h"

#ifndef CADP_MAPPO_ORACLE_FIXTURE
#error "CADP_MAPPO_ORACLE_FIXTURE must name the fixture file"
#endif

namespace cadp {
namespace {

using nn::Index;
using nn::MatrixD;
using nn::RelativeError;

constexpr int kSteps = 4, kEnvs = 2, kN = 3, kD = 7, kC = 9, kA = 5, kH = 8, kK = 2;

const nn::OracleFixture& Fixture() {
  static const auto* fixture = new nn::OracleFixture(
      CADP_MAPPO_ORACLE_FIXTURE, CADP_MAPPO_ORACLE_PYTHON, CADP_MAPPO_ORACLE_SCRIPT);
  return *fixture;
}

const MatrixD& At(const std::string& name) {
  EXPECT_TRUE(Fixture().Has(name)) << "fixture has no tensor " << name << " " << Fixture().error();
  return Fixture().At(name);
}

void SetParameters(const nn::ParameterList<double>& params, const std::string& prefix) {
  for (const auto& p : params) {
    const MatrixD& v = At(prefix + "." + p.name);
    ASSERT_EQ(v.size(), p.param->value.size()) << p.name;
    p.param->value =
        Eigen::Map<const MatrixD>(v.data(), p.param->value.rows(), p.param->value.cols());
  }
}

AgentConfig Actor(bool cadp, bool recurrent) {
  AgentConfig c;
  c.architecture = AgentArchitecture::kMappo;
  c.kind = cadp ? AgentKind::kCadp : AgentKind::kRnn;
  c.recurrent = recurrent;
  c.hidden_dim = kH;
  c.attention_heads = kK;
  c.attention_embed_dim = 4;
  // The fixture's x is the whole input.
  c.input_last_action = false;
  c.input_agent_id = false;
  return c;
}

struct ActorCase {
  bool cadp, recurrent;
  std::string key() const {
    return std::string("actor_") + (cadp ? "cadp" : "plain") + (recurrent ? "_rnn" : "_mlp");
  }
};

const ActorCase kActorCases[] = {{false, true}, {false, false}, {true, true}, {true, false}};

TEST(MappoOracleTest, ActorForwardAndGradientsMatchPyTorch) {
  ASSERT_TRUE(Fixture().error().empty()) << Fixture().error();
  for (const ActorCase& c : kActorCases) {
    for (ExecutionMode mode : {ExecutionMode::kCentralized, ExecutionMode::kDecentralized}) {
      if (!c.cadp && mode == ExecutionMode::kCentralized) continue;
      const std::string key =
          c.key() + (mode == ExecutionMode::kCentralized ? ".c" : ".d");
      Rng rng(1);
      AgentNetwork<double> net(Actor(c.cadp, c.recurrent), kN, kA, kD, &rng);
      auto params = net.NamedParameters();
      SetParameters(params, c.key());
      for (const auto& p : params) p.param->grad.setZero();
      nn::Tape<double> tape;
      MatrixD x = At("x"), h0 = At("h0");
      auto out = net.Forward(tape, tape.Input(x), tape.Input(h0), kSteps, kEnvs, mode);
      EXPECT_LT(RelativeError(out.q.value(), At(key + ".logits")), 1e-9) << key;
      nn::Var<double> scalar = nn::Sum(nn::MulConst(out.q, At("out_weight")));
      if (c.recurrent) {
        EXPECT_LT(RelativeError(out.hidden.value(), At(key + ".hidden")), 1e-9) << key;
        scalar = nn::Add(scalar, nn::Sum(nn::MulConst(out.hidden, At("hidden_weight"))));
      }
      if (c.cadp && mode == ExecutionMode::kCentralized) {
        EXPECT_LT(RelativeError(out.confidence.value(), At(key + ".confidence")), 1e-9) << key;
      }
      EXPECT_LT(RelativeError(scalar.value(), At(key + ".scalar")), 1e-9) << key;
      tape.Backward(scalar);
      for (const auto& p : params) {
        const MatrixD& want = At(key + ".grad." + p.name);
        const MatrixD got = Eigen::Map<const MatrixD>(p.param->grad.data(), want.rows(),
                                                      want.cols());
        EXPECT_LT(RelativeError(got, want), 1e-9) << key << " d/d " << p.name;
      }
    }
  }
}

TEST(MappoOracleTest, ActingPolicyStepsAsTheNetwork) {
  ASSERT_TRUE(Fixture().error().empty()) << Fixture().error();
  for (const ActorCase& c : kActorCases) {
    Rng rng(1);
    AgentNetwork<double> net(Actor(c.cadp, c.recurrent), kN, kA, kD, &rng);
    SetParameters(net.NamedParameters(), c.key());
    auto policy = Policy::FromNetwork(net, ActionOutput::kLogits);
    for (ExecutionMode mode : {ExecutionMode::kCentralized, ExecutionMode::kDecentralized}) {
      if (!c.cadp && mode == ExecutionMode::kCentralized) continue;
      const std::string key =
          c.key() + (mode == ExecutionMode::kCentralized ? ".c" : ".d");
      const MatrixD& x = At("x");
      const MatrixD& h0 = At("h0");
      std::vector<float> hidden(h0.size());
      for (Index k = 0; k < h0.size(); ++k) hidden[k] = static_cast<float>(h0.data()[k]);
      const int rows = kEnvs * kN;
      std::vector<float> obs(rows * kD), logits(rows * kA), confidence;
      if (c.cadp) confidence.resize(kEnvs * kK * kN * kN);
      std::vector<int32_t> last(rows, -1);
      for (int t = 0; t < kSteps; ++t) {
        for (int k = 0; k < rows * kD; ++k) {
          obs[k] = static_cast<float>(x.data()[static_cast<Index>(t) * rows * kD + k]);
        }
        ASSERT_TRUE(policy
                        ->Step(mode, obs, last, hidden, absl::MakeSpan(hidden),
                               absl::MakeSpan(logits), absl::MakeSpan(confidence))
                        .ok());
        const MatrixD& want = At(key + ".logits");
        for (int k = 0; k < rows * kA; ++k) {
          EXPECT_NEAR(logits[k], want.data()[static_cast<Index>(t) * rows * kA + k],
                      1e-4 * std::max(1.0, want.cwiseAbs().maxCoeff()))
              << key << " t=" << t;
        }
        if (c.cadp && mode == ExecutionMode::kCentralized) {
          const MatrixD& cw = At(key + ".confidence");
          for (size_t k = 0; k < confidence.size(); ++k) {
            EXPECT_NEAR(confidence[k], cw.data()[t * confidence.size() + k], 1e-4) << key;
          }
        }
      }
    }
  }
}

TEST(MappoOracleTest, CriticForwardAndGradientsMatchPyTorch) {
  ASSERT_TRUE(Fixture().error().empty()) << Fixture().error();
  Rng rng(1);
  CriticNetwork<double> critic(kC, kH, /*recurrent=*/true, &rng);
  auto params = critic.NamedParameters();
  SetParameters(params, "critic");
  for (const auto& p : params) p.param->grad.setZero();
  nn::Tape<double> tape;
  MatrixD x = At("critic.x"), h0 = At("h0");
  auto out = critic.Forward(tape, tape.Input(x), tape.Input(h0), kSteps);
  EXPECT_LT(RelativeError(out.value.value(), At("critic.value")), 1e-9);
  EXPECT_LT(RelativeError(out.hidden.value(), At("critic.hidden")), 1e-9);
  auto scalar = nn::Add(nn::Sum(nn::MulConst(out.value, At("critic.value_weight"))),
                        nn::Sum(nn::MulConst(out.hidden, At("hidden_weight"))));
  tape.Backward(scalar);
  for (const auto& p : params) {
    const MatrixD& want = At("critic.grad." + p.name);
    const MatrixD got =
        Eigen::Map<const MatrixD>(p.param->grad.data(), want.rows(), want.cols());
    EXPECT_LT(RelativeError(got, want), 1e-9) << "critic d/d " << p.name;
  }
}

// One PPO update (tests/oracle/mappo_oracle.py's ppo_case): GAE with ValueNorm, the advantages'
// normalisation, the chunks, ValueNorm's update, the three actor losses and the value loss, and
// every actor and critic gradient.
TEST(MappoOracleTest, OnePpoUpdateMatchesPyTorch) {
  ASSERT_TRUE(Fixture().error().empty()) << Fixture().error();
  constexpr int kL = 6, kS = kC - kN;  // the critic reads [state, id]: state size 6
  EnvironmentSpec spec;
  spec.n_agents = kN;
  spec.n_actions = kA;
  spec.obs_size = kD;
  spec.state_size = kS;
  spec.episode_limit = kL;
  LearnerConfig learner;
  learner.name = "mappo";
  learner.gamma = 0.99;
  learner.ppo.rollout_length = kL;
  learner.ppo.chunk_length = 4;
  learner.ppo.gae_lambda = 0.95;
  learner.ppo.clip = 0.2;
  learner.ppo.entropy_coef = 0.01;
  learner.ppo.value_loss_coef = 1.0;
  learner.ppo.huber_delta = 0.5;  // both branches of the Huber loss
  learner.ppo.agent_specific_state = false;
  PruningConfig pruning;
  auto created = BasicPpoLearner<double>::Create(Actor(true, true), learner, pruning, spec, 1);
  ASSERT_TRUE(created.ok()) << created.status();
  BasicPpoLearner<double>& ppo = **created;
  SetParameters(ppo.actor_parameters(), "ppo.actor");
  SetParameters(ppo.critic_parameters(), "ppo.critic");

  Rollout r;
  r.Resize(kEnvs, kL, kN, kA, kD, kC, kH);
  auto copy = [](const MatrixD& m, auto* out) {
    ASSERT_EQ(static_cast<size_t>(m.size()), out->size());
    for (Index k = 0; k < m.size(); ++k) {
      (*out)[k] = static_cast<typename std::decay_t<decltype(*out)>::value_type>(m.data()[k]);
    }
  };
  copy(At("ppo.rollout.actor_x"), &r.actor_x);
  copy(At("ppo.rollout.critic_x"), &r.critic_x);
  copy(At("ppo.rollout.avail"), &r.avail);
  copy(At("ppo.rollout.actor_h"), &r.actor_h);
  copy(At("ppo.rollout.critic_h"), &r.critic_h);
  copy(At("ppo.rollout.values"), &r.values);
  copy(At("ppo.rollout.actions"), &r.actions);
  copy(At("ppo.rollout.log_probs"), &r.log_probs);
  copy(At("ppo.rollout.rewards"), &r.rewards);
  copy(At("ppo.rollout.next_masks"), &r.next_masks);
  copy(At("ppo.rollout.starts"), &r.starts);

  std::vector<double> returns, advantages;
  ppo.ComputeReturns(r, &returns, &advantages);
  EXPECT_LT(RelativeError(Eigen::Map<const MatrixD>(returns.data(), returns.size(), 1),
                          At("ppo.returns")),
            1e-9);
  EXPECT_LT(RelativeError(Eigen::Map<const MatrixD>(advantages.data(), advantages.size(), 1),
                          At("ppo.advantages")),
            1e-9);
  const auto chunks = ppo.CutChunks(r);
  ASSERT_EQ(chunks.size(), 4u);
  const int want[4][3] = {{0, 0, 3}, {0, 3, 3}, {1, 0, 4}, {1, 4, 2}};
  for (int c = 0; c < 4; ++c) {
    EXPECT_EQ(chunks[c].env, want[c][0]);
    EXPECT_EQ(chunks[c].start, want[c][1]);
    EXPECT_EQ(chunks[c].length, want[c][2]);
  }
  PpoMinibatch<double> mb;
  ppo.Gather(r, returns, advantages, chunks, &mb);
  const PpoStats stats = ppo.ComputeGradients(mb, /*pruning_weight=*/0.7);
  auto scalar = [](double got, const std::string& name) {
    const double w = At(name)(0, 0);
    EXPECT_LT(std::abs(got - w) / std::max(std::abs(w), 1e-300), 1e-9) << name << " " << got;
  };
  scalar(ppo.value_norm().mean(), "ppo.value_norm.mean");
  scalar(ppo.value_norm().variance(), "ppo.value_norm.variance");
  scalar(stats.policy_loss, "ppo.policy_loss");
  scalar(stats.entropy, "ppo.entropy");
  scalar(stats.pruning_loss, "ppo.pruning_loss");
  scalar(stats.value_loss, "ppo.value_loss");
  EXPECT_GT(stats.clip_fraction, 0.0);  // the fixture exercises both branches of the clip
  EXPECT_LT(stats.clip_fraction, 1.0);
  for (const auto& [key, params] : {std::pair{std::string("actor"), &ppo.actor_parameters()},
                                    std::pair{std::string("critic"), &ppo.critic_parameters()}}) {
    for (const auto& p : *params) {
      const MatrixD& w = At("ppo.grad." + key + "." + p.name);
      const MatrixD got = Eigen::Map<const MatrixD>(p.param->grad.data(), w.rows(), w.cols());
      EXPECT_LT(RelativeError(got, w), 1e-9) << key << " d/d " << p.name;
    }
  }
}

}  // namespace
}  // namespace cadp
