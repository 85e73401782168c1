// A short seed-fixed CADP run on a combat scenario (CTest label `learning`): training improves
// clearly over random play, and pruning drives the confidence to the identity with CADP(D) close
// to CADP(C). Long learning results are in docs/results.md (bench/learning_curves.py).
#include <filesystem>

#include "core/envs/combat/scripted.h"
#include "core/runtime/presets.h"
#include "core/runtime/run.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

TEST(RunLearningTest, CadpOn3mBeatsRandomAndPrunesToTheIdentity) {
  RunConfig c = *PresetConfig("qmix_cadp", "combat/3m");
  c.t_max = 40000;
  c.seed = 1;
  c.exploration.epsilon_anneal_t_env = 10000;
  c.pruning.start_t_env = 15000;
  c.pruning.alpha = 10.0;  // strong, so that 25k steps of pruning reach the identity
  c.evaluation.test_interval = 5000;
  c.evaluation.test_episodes = 16;
  c.log_interval_t_env = 5000;
  const auto dir = std::filesystem::path(::testing::TempDir()) / "cadp_run_learning_test";
  std::filesystem::remove_all(dir);
  auto run = Run::Create("learn", c, dir.string(), "qmix_cadp");
  ASSERT_TRUE(run.ok()) << run.status();
  ASSERT_TRUE((*run)->Start().ok());
  ASSERT_TRUE((*run)->Wait(absl::Minutes(10)));
  ASSERT_EQ((*run)->status().state, RunState::kCompleted) << (*run)->status().error;

  auto random = combat::PlayScriptedEpisodes("combat/3m", EnvironmentOptions(), "random", 100, 1);
  ASSERT_TRUE(random.ok());
  const std::vector<Json> metrics = (*run)->Metrics();
  ASSERT_GE(metrics.size(), 4u);
  const Json& last = metrics.back();
  const Json* last_test = nullptr;
  for (const Json& r : metrics) {
    if (!r["test_c_return_mean"].is_null()) last_test = &r;
  }
  ASSERT_NE(last_test, nullptr);
  const double c_return = (*last_test)["test_c_return_mean"].number();
  const double d_return = (*last_test)["test_d_return_mean"].number();
  // Clearly better than random play (about 2 on 3m), in both modes.
  EXPECT_GT(c_return, 2.5 * random->mean_return) << "random " << random->mean_return;
  EXPECT_GT(d_return, 2.5 * random->mean_return);
  // Pruned: the confidence is nearly the identity and CADP(D) plays like CADP(C).
  EXPECT_GT(last["self_confidence"].number(), 0.95);
  EXPECT_NEAR(d_return, c_return, 0.25 * c_return + 1.0);
}

}  // namespace
}  // namespace cadp
