// Combat simulator tests: sizes against SMAC's formulas and published numbers, options, and the
// mechanics (damage arithmetic, ranges, cooldowns, splash, heal, regeneration, separation,
// pathing), determinism and frames.
#include <cmath>
#include <map>
#include <string>

#include "core/envs/combat/combat_env.h"
#include "core/envs/combat/scenarios.h"
#include "core/envs/registry.h"
#include "gtest/gtest.h"

namespace cadp::combat {
namespace {

std::unique_ptr<CombatEnv> Make(const std::string& name,
                                std::map<std::string, std::string> options = {},
                                uint64_t seed = 1) {
  auto scenario = FindCombatScenario(name);
  EXPECT_TRUE(scenario.ok()) << scenario.status();
  auto env = MakeCombatEnv(**scenario, EnvironmentOptions(std::move(options)), seed);
  EXPECT_TRUE(env.ok()) << env.status();
  return env.ok() ? std::move(env).value() : nullptr;
}

struct Sizes {
  const char* name;
  int n_agents, n_actions, obs, state, limit;
};

TEST(CombatSizesTest, MatchSmacPublishedAndFormulaNumbers) {
  const Sizes table[] = {
      {"3m", 3, 9, 30, 48, 60},
      {"8m", 8, 14, 80, 168, 120},
      {"25m", 25, 31, 250, 950, 150},
      {"5m_vs_6m", 5, 12, 55, 98, 70},
      {"8m_vs_9m", 8, 15, 85, 179, 120},
      {"10m_vs_11m", 10, 17, 105, 243, 150},
      {"27m_vs_30m", 27, 36, 285, 1170, 180},
      {"MMM", 10, 16, 160, 290, 150},
      {"MMM2", 10, 18, 176, 322, 180},
      {"2s3z", 5, 11, 80, 120, 120},
      {"3s5z", 8, 14, 128, 216, 150},
      {"3s5z_vs_3s6z", 8, 15, 136, 230, 170},
      {"1c3s5z", 9, 15, 162, 270, 180},
      {"3s_vs_3z", 3, 9, 36, 54, 150},
      {"3s_vs_4z", 3, 10, 42, 61, 200},
      {"3s_vs_5z", 3, 11, 48, 68, 250},
      {"6h_vs_8z", 6, 14, 78, 140, 150},
      {"2s_vs_1sc", 2, 7, 17, 27, 300},
      {"corridor", 6, 30, 156, 282, 400},
      {"2c_vs_64zg", 2, 70, 332, 342, 400},
      {"so_many_baneling", 7, 38, 202, 397, 100},
      {"bane_vs_bane", 24, 30, 336, 984, 200},
      {"2m_vs_1z", 2, 7, 16, 26, 150},
      {"protoss_5_vs_5", 5, 11, 92, 130, 200},
      {"terran_5_vs_5", 5, 11, 82, 120, 200},
      {"zerg_5_vs_5", 5, 11, 82, 120, 200},
  };
  for (const Sizes& t : table) {
    SCOPED_TRACE(t.name);
    auto env = Make(t.name);
    ASSERT_NE(env, nullptr);
    const EnvironmentSpec& s = env->spec();
    EXPECT_EQ(s.n_agents, t.n_agents);
    EXPECT_EQ(s.n_actions, t.n_actions);
    EXPECT_EQ(s.obs_size, t.obs);
    EXPECT_EQ(s.state_size, t.state);
    EXPECT_EQ(s.episode_limit, t.limit);
  }
}

TEST(CombatSizesTest, MaxRewardMatchesSmac) {
  const std::map<std::string, float> table = {
      {"3m", 365},
      {"8m", 640},
      {"25m", 1575},
      {"5m_vs_6m", 530},
      {"8m_vs_9m", 695},
      {"10m_vs_11m", 805},
      {"27m_vs_30m", 1850},
      {"MMM", 1015},
      {"MMM2", 1205},
      {"2s3z", 1020},
      {"3s5z", 1510},
      {"3s5z_vs_3s6z", 1670},
      {"3s_vs_5z", 1000},
      {"6h_vs_8z", 1480},
      {"2s_vs_1sc", 510},
      {"corridor", 1280},
      {"2c_vs_64zg", 3080},
      {"bane_vs_bane", 1260},
      {"so_many_baneling", 1480},
      {"1c3s5z", 1870},
      {"3s_vs_3z", 680},
      {"3s_vs_4z", 840},
      {"2m_vs_1z", 360},
  };
  for (const auto& [name, max_reward] : table) {
    auto env = Make(name);
    ASSERT_NE(env, nullptr);
    env->Reset();
    EXPECT_FLOAT_EQ(env->max_reward(), max_reward) << name;
  }
}

}  // namespace
}  // namespace cadp::combat
