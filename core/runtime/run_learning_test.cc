// Two short seed-fixed CADP-QMIX runs on combat/3m (CTest label `learning`), checked against the
// scripted baselines of the same simulator and against the two phases of CADP:
//   - advising (before T, no pruning loss): the attention is not the identity, self_confidence
//     below 0.5 at every log point (uniform attention over 3 agents is 1/3), so an attention stuck
//     at the identity from the start fails;
//   - pruned (after T): self_confidence above 0.95 at the end, and CADP(D) plays like CADP(C);
//   - learned: over the last two evaluations (64 test episodes per mode), averaged over seeds 1
//     and 2, both CADP(C) and CADP(D) win at least as often as the focus-fire script (0.42
//     since issue 11's enemy AI, 0.575 before; random and stop play win none).
// The budget is PyMARL2's fast settings (TD(lambda) 0.6, lr 1e-3, target updates every 50
// episodes) over 40k steps. Measured with seeds 1-4 (docs/testing.md), Eigen GEMM: the last two
// evaluations win C 0.97 / 0.95 / 0.81 / 0.97 and D 0.95 / 0.89 / 0.89 / 0.98; with oneDNN
// (CADP_GEMM=auto) seeds 1-4 gave C 0.67 / 0.95 / 0.78 / 0.73, D 0.50 / 0.94 / 0.73 / 0.69 (seeds
// 3-4 under auto, seed 2 under onednn 0.97 / 0.97; docs/nn.md); self_confidence is 0.33-0.37
// before T and 0.985-0.99 at the end. On the simulator after issue 11 (oneDNN, seeds 1 and 2
// averaged): C 0.84, D 0.75 against focus fire's 0.42. Long learning results are in docs/results.md
// (bench/learning_curves.py).
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "core/envs/scripted.h"
#include "core/runtime/presets.h"
#include "core/runtime/run.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

// Win rates of one seed's run over its last two evaluations, after its per-run checks.
struct SeedResult {
  double c_won = 0, d_won = 0;
};

SeedResult RunSeed(uint64_t seed) {
  RunConfig c = *PresetConfig("qmix_cadp", "combat/3m");
  c.learner.threads = 1;  // the learning bar was set with one learner thread
  c.t_max = 40000;
  c.seed = seed;
  c.exploration.epsilon_anneal_t_env = 10000;
  c.learner.td_lambda = 0.6;
  c.learner.target_update_interval_episodes = 50;
  c.learner.lr = 1e-3;
  c.pruning.start_t_env = 12000;
  c.pruning.alpha = 10.0;
  c.evaluation.test_interval = 5000;
  c.evaluation.test_episodes = 32;
  c.log_interval_t_env = 2500;
  const auto dir = std::filesystem::path(::testing::TempDir()) /
                   ("cadp_run_learning_test_" + std::to_string(seed));
  std::filesystem::remove_all(dir);
  SeedResult out;
  auto run = Run::Create("learn", c, dir.string(), "qmix_cadp");
  EXPECT_TRUE(run.ok()) << run.status();
  if (!run.ok()) return out;
  EXPECT_TRUE((*run)->Start().ok());
  // A hang guard, not a speed bar: the run takes about 1.5 minutes alone on the faster CPU, 3.5 on
  // the slower one; a run still going after 20 minutes is stuck.
  EXPECT_TRUE((*run)->Wait(absl::Minutes(20)));
  EXPECT_EQ((*run)->status().state, RunState::kCompleted) << (*run)->status().error;
  const std::vector<Json> metrics = (*run)->Metrics();
  EXPECT_GE(metrics.size(), 15u);
  std::vector<const Json*> tests;
  int advising_points = 0;
  for (const Json& r : metrics) {
    if (!r["test_c_battle_won_mean"].is_null()) tests.push_back(&r);
    if (r["phase"].string() == "advising") {
      ++advising_points;
      EXPECT_LT(r["self_confidence"].number(), 0.5)
          << "seed " << seed << ", advising at t_env " << r["t_env"].number();
    }
  }
  EXPECT_GE(advising_points, 4);
  EXPECT_GE(tests.size(), 2u);
  if (tests.size() < 2) return out;
  const Json& a = *tests[tests.size() - 2];
  const Json& b = *tests.back();
  out.c_won = (a["test_c_battle_won_mean"].number() + b["test_c_battle_won_mean"].number()) / 2;
  out.d_won = (a["test_d_battle_won_mean"].number() + b["test_d_battle_won_mean"].number()) / 2;
  std::cout << "seed " << seed << ": test win rate C " << out.c_won << " D " << out.d_won << "\n";
  // Pruned: the confidence is nearly the identity and CADP(D) plays like CADP(C).
  EXPECT_GT(metrics.back()["self_confidence"].number(), 0.95) << "seed " << seed;
  EXPECT_NEAR(out.d_won, out.c_won, 0.2) << "seed " << seed;
  return out;
}

// Seeds 1 and 2, the win rates averaged: one seed's trajectory moves with any float32 rounding
// change (a GEMM backend's, docs/nn.md: seed 1 went from C 0.97 / D 0.95 with Eigen to
// 0.67 / 0.50 under CADP_GEMM=auto, seed 2 from 0.95 / 0.89 to 0.95 / 0.94).
TEST(RunLearningTest, CadpOn3mWinsAndPrunesToTheIdentity) {
  auto focus =
      PlayScriptedEpisodes("combat/3m", EnvironmentOptions(), "focus-fire", 200, 1);
  ASSERT_TRUE(focus.ok()) << focus.status();
  auto random = PlayScriptedEpisodes("combat/3m", EnvironmentOptions(), "random", 100, 1);
  ASSERT_TRUE(random.ok()) << random.status();
  const double bar = focus->win_rate;
  EXPECT_GT(bar, random->win_rate + 0.3);
  const SeedResult one = RunSeed(1), two = RunSeed(2);
  const double c_won = (one.c_won + two.c_won) / 2, d_won = (one.d_won + two.d_won) / 2;
  std::cout << "mean test win rate C " << c_won << " D " << d_won << "; focus-fire " << bar
            << ", random " << random->win_rate << "\n";
  EXPECT_GE(c_won, bar) << "CADP(C) against focus-fire";
  EXPECT_GE(d_won, bar) << "CADP(D) against focus-fire";
}

// MAPPO (issue 13) on combat/3m, seed 1, with more updates per step than the preset (rollouts of
// 100 steps, actor lr 1e-3) so that it learns within the label's budget:
//   - mappo, 30k steps: the last two evaluations win at least 0.3 more often than random play;
//   - mappo_cadp, 60k steps with pruning from 25k (alpha 10): self_confidence above 0.95 at the
//     end, CADP(D) within 0.1 of CADP(C) over the last two evaluations, both beating random.
// Measured (seeds 1 / 2, 32 test episodes): mappo last two 0.55 / 0.72 (random 0); mappo_cadp C
// 0.95 / 1.0, D 0.92 / 0.94, self_confidence 0.987 / 0.989; about 10 s and 25 s on the faster CPU.
std::vector<Json> RunMappo(const char* preset, int64_t t_max) {
  RunConfig c = *PresetConfig(preset, "combat/3m");
  c.t_max = t_max;
  c.seed = 1;
  c.learner.ppo.rollout_length = 100;
  c.learner.lr = 1e-3;
  c.pruning.start_t_env = 25000;
  c.pruning.alpha = 10.0;
  c.evaluation.test_interval = 10000;
  c.evaluation.test_episodes = 32;
  const auto dir = std::filesystem::path(::testing::TempDir()) / ("cadp_run_learning_" +
                                                                  std::string(preset));
  std::filesystem::remove_all(dir);
  auto run = Run::Create("learn", c, dir.string(), preset);
  EXPECT_TRUE(run.ok()) << run.status();
  if (!run.ok()) return {};
  EXPECT_TRUE((*run)->Start().ok());
  EXPECT_TRUE((*run)->Wait(absl::Minutes(20)));  // a hang guard, not a speed bar
  EXPECT_EQ((*run)->status().state, RunState::kCompleted) << (*run)->status().error;
  return (*run)->Metrics();
}

// The mean of `key` over the last two records that have it (-1 when fewer than two do).
double LastTwo(const std::vector<Json>& metrics, const char* key) {
  std::vector<double> values;
  for (const Json& r : metrics) {
    if (!r[key].is_null()) values.push_back(r[key].number());
  }
  if (values.size() < 2) return -1;
  return (values[values.size() - 2] + values.back()) / 2;
}

TEST(RunLearningTest, MappoBeatsRandomAndCadpMappoPrunesToTheIdentity) {
  auto random = PlayScriptedEpisodes("combat/3m", EnvironmentOptions(), "random", 100, 1);
  ASSERT_TRUE(random.ok()) << random.status();
  const std::vector<Json> plain = RunMappo("mappo", 30000);
  const double won = LastTwo(plain, "test_battle_won_mean");
  std::cout << "mappo: test win rate " << won << ", random " << random->win_rate << "\n";
  EXPECT_GE(won, random->win_rate + 0.3);

  const std::vector<Json> cadp = RunMappo("mappo_cadp", 60000);
  ASSERT_FALSE(cadp.empty());
  const double c_won = LastTwo(cadp, "test_c_battle_won_mean");
  const double d_won = LastTwo(cadp, "test_d_battle_won_mean");
  const double self_confidence = cadp.back()["self_confidence"].number();
  std::cout << "mappo_cadp: test win rate C " << c_won << " D " << d_won << ", self_confidence "
            << self_confidence << "\n";
  EXPECT_GT(self_confidence, 0.95);
  EXPECT_NEAR(d_won, c_won, 0.1);
  EXPECT_GE(c_won, random->win_rate + 0.3);
  EXPECT_GE(d_won, random->win_rate + 0.3);
}

}  // namespace
}  // namespace cadp
