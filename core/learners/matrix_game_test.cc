// The one-step non-monotonic matrix game (QTRAN/QPLEX/WQMIX papers; baselines-vd-pg.md section 5)
// from uniform exploration data (epsilon 1: every batch holds uniformly random joint actions).
// QPLEX represents the full payoff; QTRAN-base, OW-QMIX and CW-QMIX (alpha 0.1) make the optimum
// (A, A) = 8 the greedy joint action; VDN and QMIX, restricted to monotonic factorizations, settle
// in the {B, C}^2 block, VDN at its least-squares additive fit. Label: learning.
//
// Pinned configuration (every method): RNN agents (hidden 64, inputs obs + last action + agent
// id), Adam lr 5e-4, gradient clip 10, 1000 learner steps on batches of 128 one-step episodes with
// uniformly random joint actions, seeds 1, 2 and 3 (learner seed s, data stream Rng(100 + s)); the
// QPLEX test alone keeps its earlier budget, 3000 steps of 32 episodes, seed 1, data Rng(2).
// Mixers: QMIX is PyMARL's (embed 32, single-layer hypernetworks); OW-QMIX and CW-QMIX are wqmix's
// configs (QMIX embed 32 with two-layer hypernetworks of 64, central RNN agent 64, loss
// coefficients 1) with alpha 0.1 and a feed-forward Q-hat* 64 wide (256 on SMAC); QTRAN-base is
// PyMARL's qtran.yaml (qtran_paper, small, embed 64, lambda_opt 1, lambda_nopt 0.1); QPLEX the
// QPLEX paper's general matrix-game mixer (qplex.yaml: dmaq DMAQer weights, weighted head,
// adv_hypernet_layers 3, adv_hypernet_embed 64, num_kernel 10, hypernet_embed 64). One-step
// episodes never bootstrap (y = r), so target updates do not matter.
//
// Each test prints its per-seed table: the greedy joint action of the decentralized agents, the
// learned joint value there (Q_tot, or QTRAN's Q_jt) and its payoff.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "core/envs/registry.h"
#include "core/learners/max_q_learner.h"
#include "core/learners/q_learner.h"
#include "core/learners/qtran_learner.h"
#include "core/util/logging.h"

namespace cadp {
namespace {

// The shared budget: 1000 steps of 128 episodes. With batches of 32, VDN's table wandered up to
// 0.8 from its least-squares values (the batches' cell frequencies move the fit; measured over
// seeds 1-3 at 3000 and 5000 steps, Adam and RMSprop alike); with 128 it stays within 0.31.
constexpr int kSteps = 1000;
constexpr int kBatch = 128;
// QPLEX's own budget (its test's configuration from before the other methods joined).
constexpr int kQplexSteps = 3000;
constexpr int kQplexBatch = 32;
// Weighted QMIX's Q-hat* width: wqmix's 256 for SMAC, 64 here (the game has nine joint actions;
// 256 doubles the test's time and recovers the optimum alike, measured on seeds 1-3).
constexpr int kCentralEmbed = 64;
constexpr double kAlpha = 0.1;
const uint64_t kSeeds[] = {1, 2, 3};
const double kPayoff[3][3] = {{8, -12, -12}, {-12, 0, 0}, {-12, 0, 0}};
const char kActionNames[] = "ABC";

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
  double q_tot[3][3];  // the learned joint value of each cell (Q_tot; QTRAN's Q_jt)
  int greedy[2];       // the decentralized agents' greedy actions
  bool optimal() const { return greedy[0] == 0 && greedy[1] == 0; }
  double greedy_value() const { return q_tot[greedy[0]][greedy[1]]; }
};

std::unique_ptr<Environment> Game() {
  auto env = MakeEnvironment("matrix/nonmonotonic", EnvironmentOptions(), 1);
  CADP_CHECK(env.ok()) << env.status();
  return *std::move(env);
}

AgentConfig Agent() {
  AgentConfig agent;
  agent.kind = AgentKind::kRnn;
  return agent;
}

// Trains `learner` for `steps` steps of `batch` uniformly random joint actions from
// Rng(data_seed), then reads its joint values of the nine cells and its agents' greedy actions.
template <typename Learner>
Result Train(Learner& learner, Environment& env, uint64_t data_seed, int steps, int batch,
             const std::function<std::vector<double>(Learner&, const EpisodeBatch&)>& joint) {
  Rng rng(data_seed);
  std::vector<std::pair<int, int>> actions(batch);
  for (int step = 0; step < steps; ++step) {
    for (auto& a : actions) {
      a = {static_cast<int>(rng.UniformInt(3)), static_cast<int>(rng.UniformInt(3))};
    }
    learner.Train(Batch(env, actions), 0.0);
  }
  std::vector<std::pair<int, int>> cells;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) cells.push_back({a, b});
  }
  const std::vector<double> q = joint(learner, Batch(env, cells));
  Result result;
  for (int k = 0; k < 9; ++k) result.q_tot[k / 3][k % 3] = q[k];
  // Greedy decentralized actions: argmax_a Q_i at the first step.
  auto policy = learner.Snapshot();
  env.Reset();
  std::vector<float> obs(2 * env.spec().obs_size), hidden(2 * policy->hidden_size()), qs(6);
  env.WriteObservations(absl::MakeSpan(obs));
  std::vector<int32_t> last = {-1, -1};
  CADP_CHECK(policy
                 ->Step(ExecutionMode::kDecentralized, obs, last, hidden, absl::MakeSpan(hidden),
                        absl::MakeSpan(qs), {})
                 .ok());
  for (int i = 0; i < 2; ++i) {
    result.greedy[i] = static_cast<int>(
        std::max_element(qs.begin() + 3 * i, qs.begin() + 3 * i + 3) - (qs.begin() + 3 * i));
  }
  return result;
}

Result TrainQLearner(const MixerConfig& mixer, uint64_t seed, uint64_t data_seed, int steps,
                     int batch) {
  auto env = Game();
  auto learner =
      QLearner::Create(Agent(), mixer, LearnerConfig(), PruningConfig(), env->spec(), seed);
  CADP_CHECK(learner.ok()) << learner.status();
  return Train<QLearner>(**learner, *env, data_seed, steps, batch,
                         [](QLearner& l, const EpisodeBatch& b) { return l.MixedQValues(b); });
}

Result TrainWeightedQmix(WqmixWeighting weighting, uint64_t seed) {
  auto env = Game();
  MixerConfig mixer;
  mixer.Set("qmix", "hypernet_layers", 2).Set("qmix", "hypernet_embed", 64);
  LearnerConfig config;
  config.wqmix.weighting = weighting;
  config.wqmix.alpha = kAlpha;
  config.wqmix.central_embed_dim = kCentralEmbed;
  auto learner = MaxQLearner::Create(Agent(), mixer, config, env->spec(), seed);
  CADP_CHECK(learner.ok()) << learner.status();
  return Train<MaxQLearner>(
      **learner, *env, 100 + seed, kSteps, kBatch,
      [](MaxQLearner& l, const EpisodeBatch& b) { return l.MixedQValues(b); });
}

Result TrainQtran(uint64_t seed) {
  auto env = Game();
  auto learner = QtranLearner::Create(Agent(), LearnerConfig(), env->spec(), seed);
  CADP_CHECK(learner.ok()) << learner.status();
  return Train<QtranLearner>(
      **learner, *env, 100 + seed, kSteps, kBatch,
      [](QtranLearner& l, const EpisodeBatch& b) { return l.JointQValues(b); });
}

std::string Table(const Result& r) {
  std::string s;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) s += absl::StrFormat("%8.3f ", r.q_tot[a][b]);
    s += "\n";
  }
  return s +
         absl::StrFormat("greedy (%c, %c)", kActionNames[r.greedy[0]], kActionNames[r.greedy[1]]);
}

// Trains `method` on each seed and prints the per-seed table; returns the results in seed order.
std::vector<Result> PerSeed(const std::string& method,
                            const std::function<Result(uint64_t seed)>& train) {
  std::vector<Result> results;
  for (uint64_t seed : kSeeds) {
    results.push_back(train(seed));
    const Result& r = results.back();
    std::cout << absl::StrFormat("%s seed %d: greedy (%c, %c), joint value %.3f, payoff %g\n",
                                 method, seed, kActionNames[r.greedy[0]], kActionNames[r.greedy[1]],
                                 r.greedy_value(), kPayoff[r.greedy[0]][r.greedy[1]])
              << Table(r) << "\n";
  }
  return results;
}

int Optimal(const std::vector<Result>& results) {
  return static_cast<int>(
      std::count_if(results.begin(), results.end(), [](const Result& r) { return r.optimal(); }));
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
  const Result r = TrainQLearner(mixer, 1, 2, kQplexSteps, kQplexBatch);
  std::cout << "QPLEX Q_tot:\n" << Table(r) << "\n";
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      EXPECT_NEAR(r.q_tot[a][b], kPayoff[a][b], 0.5) << "cell " << a << "," << b << "\n"
                                                     << Table(r);
    }
  }
  EXPECT_TRUE(r.optimal()) << Table(r);
}

// VDN's additive Q_tot = Q_1 + Q_2 fitted by least squares to uniform data is row mean + column
// mean - grand mean: (A,A) -6.22, (A,B/C) -4.89, (B/C,B/C) -3.56 (baselines-vd-pg.md 5.2).
TEST(MatrixGameTest, VdnFitsTheLeastSquaresAdditiveTableAndMissesTheOptimum) {
  MixerConfig mixer;
  mixer.name = "vdn";
  const std::vector<Result> results = PerSeed(
      "VDN", [&](uint64_t seed) { return TrainQLearner(mixer, seed, 100 + seed, kSteps, kBatch); });
  double row[3] = {0, 0, 0}, grand = 0;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      row[a] += kPayoff[a][b] / 3;
      grand += kPayoff[a][b] / 9;
    }
  }
  for (size_t k = 0; k < results.size(); ++k) {
    const Result& r = results[k];
    EXPECT_FALSE(r.optimal()) << "seed " << kSeeds[k] << "\n" << Table(r);
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) {
        // The payoff is symmetric, so column means are row means.
        EXPECT_NEAR(r.q_tot[a][b], row[a] + row[b] - grand, 0.7)
            << "seed " << kSeeds[k] << " cell " << a << "," << b << "\n"
            << Table(r);
      }
    }
  }
}

TEST(MatrixGameTest, QmixMissesTheOptimum) {
  MixerConfig mixer;
  mixer.name = "qmix";
  const std::vector<Result> results = PerSeed("QMIX", [&](uint64_t seed) {
    return TrainQLearner(mixer, seed, 100 + seed, kSteps, kBatch);
  });
  for (size_t k = 0; k < results.size(); ++k) {
    const Result& r = results[k];
    EXPECT_FALSE(r.optimal()) << "seed " << kSeeds[k] << "\n" << Table(r);
    // Monotonic mixing from uniform data lands in the second basin (baselines-vd-pg.md 5.2): row
    // A and column A collapse to one value near -8 (the mean of their payoffs 8 and four -12s),
    // (A, A) included, and the {B, C}^2 block fits its payoff 0. VDN's additive fit
    // (-6.2 / -4.9 / -3.6) or the true payoff fails this.
    double lo = 1e9, hi = -1e9;
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) {
        if (a == 0 || b == 0) {
          EXPECT_NEAR(r.q_tot[a][b], -8.5, 1.5)
              << "seed " << kSeeds[k] << " cell " << a << "," << b << "\n"
              << Table(r);
          lo = std::min(lo, r.q_tot[a][b]);
          hi = std::max(hi, r.q_tot[a][b]);
        } else {
          EXPECT_NEAR(r.q_tot[a][b], 0.0, 0.5)
              << "seed " << kSeeds[k] << " cell " << a << "," << b << "\n"
              << Table(r);
        }
      }
    }
    EXPECT_LT(hi - lo, 0.5) << "seed " << kSeeds[k] << ": row and column A do not collapse\n"
                            << Table(r);
  }
}

// The methods built to escape monotonicity: the optimum is the greedy joint action in at least two
// of the three seeds (baselines-vd-pg.md 5.3: 5 of 5 seeds for each in the reference sanity run).
TEST(MatrixGameTest, QtranFindsTheOptimum) {
  const std::vector<Result> results = PerSeed("QTRAN", TrainQtran);
  EXPECT_GE(Optimal(results), 2);
}

TEST(MatrixGameTest, OwQmixFindsTheOptimum) {
  const std::vector<Result> results = PerSeed("OW-QMIX", [](uint64_t seed) {
    return TrainWeightedQmix(WqmixWeighting::kOptimistic, seed);
  });
  EXPECT_GE(Optimal(results), 2);
}

TEST(MatrixGameTest, CwQmixFindsTheOptimum) {
  const std::vector<Result> results = PerSeed(
      "CW-QMIX", [](uint64_t seed) { return TrainWeightedQmix(WqmixWeighting::kCentral, seed); });
  EXPECT_GE(Optimal(results), 2);
}

}  // namespace
}  // namespace cadp
