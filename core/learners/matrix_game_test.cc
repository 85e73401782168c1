// The one-step non-monotonic matrix game (QTRAN/QPLEX papers; baselines-vd-pg.md section 5) from
// uniform exploration data (epsilon 1): QPLEX represents the full payoff and its greedy joint
// action is the optimum (A, A) = 8; VDN and QMIX, restricted to monotonic factorizations, settle in
// the {B, C}^2 block. Label: learning.
//
// Pinned configuration: RNN agents (hidden 64, inputs obs + last action + agent id), batch 32 of
// random joint actions, Adam lr 5e-4, gradient clip 10, 3000 steps, seed 1. QMIX is PyMARL's
// (embed 32, single-layer hypernetworks); QPLEX the QPLEX paper's general matrix-game mixer
// (qplex.yaml: dmaq DMAQer weights, weighted head, adv_hypernet_layers 3, adv_hypernet_embed 64,
// num_kernel 10, hypernet_embed 64).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <string>
#include <vector>

#include "core/envs/registry.h"
#include "core/learners/q_learner.h"
#include "core/util/logging.h"

namespace cadp {
namespace {

constexpr int kSteps = 3000;
const double kPayoff[3][3] = {{8, -12, -12}, {-12, 0, 0}, {-12, 0, 0}};

// B episodes of one step with the given joint actions (a0, a1) per episode.
EpisodeBatch Batch(Environment& env, const std::vector<std::pair<int, int>>& joint) {
  const EnvironmentSpec& spec = env.spec();
  EpisodeBatch b;
  b.batch_size = static_cast<int>(joint.size());
  b.max_t = 1;
  b.n_agents = spec.n_agents;
  b.obs_size = spec.obs_size;
  b.state_size = spec.state_size;
  b.n_actions = spec.n_actions;
  b.Resize();
  const int N = spec.n_agents, O = spec.obs_size, S = spec.state_size, A = spec.n_actions;
  for (int e = 0; e < b.batch_size; ++e) {
    env.Reset();
    for (int t = 0; t < 2; ++t) {
      // Slot 1 (after the terminal step) repeats slot 0's views; it is never bootstrapped from.
      env.WriteObservations(absl::MakeSpan(b.obs.data() + (e * 2 + t) * N * O, N * O));
      env.WriteState(absl::MakeSpan(b.state.data() + (e * 2 + t) * S, S));
      env.WriteAvailActions(absl::MakeSpan(b.avail_actions.data() + (e * 2 + t) * N * A, N * A));
    }
    b.actions[e * N] = joint[e].first;
    b.actions[e * N + 1] = joint[e].second;
    auto r = env.Step({joint[e].first, joint[e].second});
    CADP_CHECK(r.ok());
    b.reward[e] = r->reward;
    b.terminated[e] = r->terminated ? 1 : 0;
    b.filled[e] = 1;
  }
  return b;
}

struct Result {
  double q_tot[3][3];
  int greedy[2];
};

Result Train(const MixerConfig& mixer) {
  auto env_or = MakeEnvironment("matrix/nonmonotonic", EnvironmentOptions(), 1);
  CADP_CHECK(env_or.ok());
  Environment& env = **env_or;
  AgentConfig agent;
  agent.kind = AgentKind::kRnn;
  LearnerConfig config;
  PruningConfig pruning;
  auto learner = QLearner::Create(agent, mixer, config, pruning, env.spec(), 1);
  CADP_CHECK(learner.ok()) << learner.status();
  Rng rng(2);
  std::vector<std::pair<int, int>> joint(32);
  for (int step = 0; step < kSteps; ++step) {
    for (auto& j : joint)
      j = {static_cast<int>(rng.UniformInt(3)), static_cast<int>(rng.UniformInt(3))};
    (*learner)->Train(Batch(env, joint), 0.0);
  }
  std::vector<std::pair<int, int>> cells;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) cells.push_back({a, b});
  }
  const std::vector<double> q = (*learner)->MixedQValues(Batch(env, cells));
  Result result;
  for (int k = 0; k < 9; ++k) result.q_tot[k / 3][k % 3] = q[k];
  // Greedy decentralized actions: argmax_a Q_i at the first step.
  auto policy = (*learner)->Snapshot();
  env.Reset();
  std::vector<float> obs(2 * env.spec().obs_size), hidden(2 * policy->hidden_size()), qs(6);
  env.WriteObservations(absl::MakeSpan(obs));
  std::vector<int32_t> last = {-1, -1};
  CADP_CHECK(policy
                 ->Step(ExecutionMode::kDecentralized, obs, last, hidden, absl::MakeSpan(hidden),
                        absl::MakeSpan(qs), {})
                 .ok());
  for (int i = 0; i < 2; ++i) {
    int best = 0;
    for (int a = 1; a < 3; ++a) {
      if (qs[i * 3 + a] > qs[i * 3 + best]) best = a;
    }
    result.greedy[i] = best;
  }
  return result;
}

std::string Table(const Result& r) {
  std::string s;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) s += std::to_string(r.q_tot[a][b]) + " ";
    s += "\n";
  }
  return s + "greedy " + std::to_string(r.greedy[0]) + "," + std::to_string(r.greedy[1]);
}

TEST(MatrixGameTest, QplexRecoversThePayoffAndTheOptimum) {
  MixerConfig mixer;
  mixer.name = "qplex";
  mixer.Set("qplex", "weights", "general")
      .Set("qplex", "weighted_head", true)
      .Set("qplex", "adv_hypernet_layers", 3)
      .Set("qplex", "adv_hypernet_embed", 64)
      .Set("qplex", "num_kernel", 10)
      .Set("qplex", "attention_embed", 64);
  const Result r = Train(mixer);
  std::cout << "QPLEX Q_tot:\n" << Table(r) << "\n";
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      EXPECT_NEAR(r.q_tot[a][b], kPayoff[a][b], 0.5) << "cell " << a << "," << b << "\n"
                                                     << Table(r);
    }
  }
  EXPECT_EQ(r.greedy[0], 0) << Table(r);
  EXPECT_EQ(r.greedy[1], 0) << Table(r);
}

TEST(MatrixGameTest, VdnMissesTheOptimum) {
  MixerConfig mixer;
  mixer.name = "vdn";
  const Result r = Train(mixer);
  std::cout << "VDN Q_tot:\n" << Table(r) << "\n";
  EXPECT_FALSE(r.greedy[0] == 0 && r.greedy[1] == 0) << Table(r);
  // The least-squares additive fit: (A,A) -6.22, (B/C,B/C) -3.56 (baselines-vd-pg.md 5.2).
  EXPECT_NEAR(r.q_tot[0][0], -6.22, 1.0) << Table(r);
  EXPECT_NEAR(r.q_tot[1][1], -3.56, 1.0) << Table(r);
}

TEST(MatrixGameTest, QmixMissesTheOptimum) {
  MixerConfig mixer;
  mixer.name = "qmix";
  const Result r = Train(mixer);
  std::cout << "QMIX Q_tot:\n" << Table(r) << "\n";
  // Monotonic mixing from uniform data lands in the second basin (baselines-vd-pg.md 5.2): row A
  // and column A collapse to one value near -8 (the mean of their payoffs 8 and four -12s;
  // measured -9.0 here, -7.5 to -8.6 with RMSprop), (A, A) included, and the {B, C}^2 block fits
  // its payoff 0. VDN's additive fit (-6.2 / -4.9 / -3.6) or the true payoff fails this.
  double lo = 1e9, hi = -1e9;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      if (a == 0 || b == 0) {
        EXPECT_NEAR(r.q_tot[a][b], -8.5, 1.5) << "cell " << a << "," << b << "\n" << Table(r);
        lo = std::min(lo, r.q_tot[a][b]);
        hi = std::max(hi, r.q_tot[a][b]);
      } else {
        EXPECT_NEAR(r.q_tot[a][b], 0.0, 0.5) << "cell " << a << "," << b << "\n" << Table(r);
      }
    }
  }
  EXPECT_LT(hi - lo, 0.5) << "row and column A do not collapse\n" << Table(r);
  EXPECT_NE(r.greedy[0], 0) << Table(r);
  EXPECT_NE(r.greedy[1], 0) << Table(r);
}

}  // namespace
}  // namespace cadp
