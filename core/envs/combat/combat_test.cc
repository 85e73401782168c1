// Combat simulator tests: sizes against SMAC's formulas and published numbers, options, and the
// mechanics (damage arithmetic, ranges, cooldowns, splash, heal, regeneration, separation,
// pathing), determinism and frames.
#include <cmath>
#include <map>
#include <optional>
#include <string>
#include <vector>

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

EnvironmentOptions Options(std::map<std::string, std::string> values) {
  return EnvironmentOptions(std::move(values));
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

// ---------------------------------------------------------------------------------------------
// Mechanics on a purpose-built flat map: one allied unit type against one enemy type.

CombatScenario Duel(UnitType ally, int n_ally, UnitType enemy, int n_enemy) {
  CombatScenario s;
  s.name = "duel";
  s.episode_limit = 100;
  s.ally_race = Stats(ally).race;
  s.enemy_race = Stats(enemy).race;
  s.groups = {{true, ally, n_ally, 4, 4}, {false, enemy, n_enemy, 28, 28}};
  s.enemy_order = EnemyOrder::kNone;
  s.ground.Set(0, kMapSize, 0, kMapSize, true);
  s.cliff = s.ground;
  return s;
}

class MechanicsTest : public ::testing::Test {
 protected:
  void Build(UnitType ally, int n_ally, UnitType enemy, int n_enemy) {
    scenario_ = Duel(ally, n_ally, enemy, n_enemy);
    auto env = MakeCombatEnv(scenario_, EnvironmentOptions(), 1);
    ASSERT_TRUE(env.ok()) << env.status();
    env_ = std::move(env).value();
    env_->Reset();
  }
  Unit& U(int i) { return env_->mutable_units()[i]; }
  void Place(int i, float x, float y) {
    U(i).x = x;
    U(i).y = y;
  }
  // Steps with `actions`; returns the result.
  StepResult Step(std::vector<int32_t> actions) {
    auto r = env_->Step(actions);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : StepResult();
  }

  CombatScenario scenario_;
  std::unique_ptr<CombatEnv> env_;
};

TEST_F(MechanicsTest, ShieldsAbsorbFirstThenArmorPerHitWithBonus) {
  Build(UnitType::kMarauder, 1, UnitType::kStalker, 1);
  Place(0, 10, 10);
  Place(1, 15, 10);  // within the marauder's range 6 + radii
  U(1).shield = 5;
  U(1).since_damage = 0;  // no shield regeneration during the test
  Step({kFirstTargetAction});
  // 10 + 10 (armored) = 20: 5 absorbed by the shield, 15 - 1 armor = 14 from HP; one shot in 0.5 s.
  EXPECT_FLOAT_EQ(U(1).shield, 0);
  EXPECT_FLOAT_EQ(U(1).health, 80 - 14);
}

TEST_F(MechanicsTest, ZealotHitsTwiceAndArmorAppliesToEachHit) {
  Build(UnitType::kZealot, 1, UnitType::kStalker, 1);
  Place(0, 10, 10);
  Place(1, 11.2f, 10);  // edge distance 0.075 < melee range 0.1
  U(1).shield = 0;
  U(1).since_damage = 0;
  Step({kFirstTargetAction});
  EXPECT_FLOAT_EQ(U(1).health, 80 - 2 * (8 - 1));
}

TEST_F(MechanicsTest, WeaponRangeIsEdgeToEdgeAndAttackOrdersChase) {
  Build(UnitType::kMarine, 1, UnitType::kZealot, 1);
  const float reach = 5 + 0.375f + 0.5f;  // range + both radii
  Place(0, 10, 10);
  Place(1, 10 + reach - 0.05f, 10);
  env_->TickForTest();  // no order yet: nothing happens
  EXPECT_FLOAT_EQ(U(1).shield, 50);
  U(0).target = 1;
  env_->TickForTest();
  EXPECT_LT(U(1).shield, 50) << "in range: fires at once";
  EXPECT_FLOAT_EQ(U(0).x, 10) << "does not move while in range";

  Build(UnitType::kMarine, 1, UnitType::kZealot, 1);
  Place(0, 10, 10);
  Place(1, 10 + reach + 0.5f, 10);
  U(0).target = 1;
  env_->TickForTest();
  EXPECT_FLOAT_EQ(U(1).shield, 50) << "out of range: no shot";
  EXPECT_NEAR(U(0).x, 10 + 2.25f / 16, 1e-5) << "walks toward the target at its speed";
  for (int t = 0; t < 8; ++t) env_->TickForTest();
  EXPECT_LT(U(1).shield, 50) << "caught up and fired";
}

TEST_F(MechanicsTest, CooldownSpacesShotsBySc2Timing) {
  Build(UnitType::kMarine, 1, UnitType::kSpineCrawler, 1);
  Place(0, 10, 10);
  Place(1, 15, 10);
  // The marine's shots show in the crawler's HP (armor 2: 4 per shot).
  std::vector<int> shot_ticks;
  float hp = U(1).health;
  for (int t = 0; t < 16 * 6; ++t) {
    U(0).target = 1;
    U(0).health = 45;  // keep the marine alive
    env_->TickForTest();
    if (U(1).health < hp - 1e-3f) shot_ticks.push_back(t);
    hp = U(1).health;
  }
  ASSERT_GE(shot_ticks.size(), 5u);
  for (size_t i = 1; i < shot_ticks.size(); ++i) {
    const int gap = shot_ticks[i] - shot_ticks[i - 1];
    // 0.861 s plus SC2's random delay in [-1/16, 2/16) s: 13 to 16 ticks.
    EXPECT_GE(gap, 13);
    EXPECT_LE(gap, 16);
  }
}

TEST_F(MechanicsTest, BanelingExplodesOnContactAndDies) {
  Build(UnitType::kBaneling, 1, UnitType::kZergling, 3);
  Place(0, 10, 10);
  Place(1, 10.8f, 10);     // in contact range (edge 0.05 <= 0.25)
  Place(2, 10.8f, 11.6f);  // 1.78 from the baneling: within 2.2 + 0.375
  Place(3, 13.5f, 10);     // 3.5 away: outside the splash
  U(0).target = 1;
  env_->TickForTest();
  EXPECT_FALSE(U(0).alive) << "the baneling dies in its explosion";
  EXPECT_FALSE(U(1).alive) << "16 + 19 (light) = 35 kills a zergling";
  EXPECT_FALSE(U(2).alive);
  EXPECT_TRUE(U(3).alive);
  EXPECT_FLOAT_EQ(U(3).health, 35);
}

TEST_F(MechanicsTest, ColossusBeamHitsAcrossTheShotLine) {
  Build(UnitType::kColossus, 1, UnitType::kZealot, 3);
  Place(0, 10, 10);
  Place(1, 17, 10);     // target: centre distance 7 (<= 7 + 1 + 0.5)
  Place(2, 17, 11.2f);  // beside the target, across the shot line: hit
  Place(3, 18.4f, 10);  // behind the target, along the shot line: missed
  U(0).target = 1;
  env_->TickForTest();
  // 2 hits of 10 (zealots are light: +5 each) = 30 into 50 shields.
  EXPECT_FLOAT_EQ(U(1).shield, 50 - 30);
  EXPECT_FLOAT_EQ(U(2).shield, 50 - 30);
  EXPECT_FLOAT_EQ(U(3).shield, 50);
}

TEST_F(MechanicsTest, MedivacHealsWithEnergy) {
  Build(UnitType::kMedivac, 1, UnitType::kMarine, 1);
  // Put a damaged friendly marine in slot... the duel has one ally, so heal the medivac's target
  // through a second duel with two allies.
  scenario_ = Duel(UnitType::kMarine, 1, UnitType::kMarine, 1);
  scenario_.groups = {{true, UnitType::kMedivac, 1, 4, 4},
                      {true, UnitType::kMarine, 1, 6, 4},
                      {false, UnitType::kMarine, 1, 28, 28}};
  auto env = MakeCombatEnv(scenario_, EnvironmentOptions(), 1);
  ASSERT_TRUE(env.ok());
  env_ = std::move(env).value();
  env_->Reset();
  ASSERT_EQ(U(0).type, UnitType::kMarine);  // SMAC order: marine before medivac
  ASSERT_EQ(U(1).type, UnitType::kMedivac);
  Place(0, 10, 10);
  Place(1, 12, 10);
  U(0).health = 20;
  const float energy = U(1).energy;
  Step({kStop, kFirstTargetAction + 0});
  Step({kStop, kFirstTargetAction + 0});  // 1 game-second of healing
  EXPECT_NEAR(U(0).health, 20 + 9, 1e-3);
  EXPECT_NEAR(U(1).energy, energy - 3 + 0.5625f, 1e-3) << "3 HP per energy, 0.5625/s regen";
}

// ---------------------------------------------------------------------------------------------
// The enemy AI and the tick order (issue 11): how SC2's units acquire, answer, chase and give up,
// and that both sides act on the same game loop.

// A marine that turns away from an enemy marine that has it in range is shot as it goes: both
// act on the tick's starting state. (When the agents moved first, the enemy only ever saw it out
// of range, and pulling back was free.) Range slop keeps the enemy firing for the next steps.
TEST_F(MechanicsTest, RetreatingUnitChasedByAnEqualEnemyTakesFire) {
  Build(UnitType::kMarine, 1, UnitType::kMarine, 1);
  Place(0, 10, 10);
  Place(1, 10 + 5.7f, 10);  // edge distance 4.95: in range
  U(1).target = 0;
  U(1).cooldown = 0;
  Step({kMoveWest});
  EXPECT_LT(U(0).health, 45) << "shot in the tick it turned away";
}

// Range slop: a unit that has fired at its target keeps firing without stepping closer while the
// target stays within range + 1, so a target that backs off one step is still hit.
TEST_F(MechanicsTest, AnEngagedUnitFiresWithinRangeSlop) {
  Build(UnitType::kMarine, 1, UnitType::kMarine, 1);
  Place(0, 10, 10);
  Place(1, 10 + 5.7f, 10);
  U(1).health = 1000;
  U(0).target = 1;
  env_->TickForTest();
  ASSERT_LT(U(1).health, 1000) << "first shot";
  Place(1, 10 + 6.4f, 10);  // edge distance 5.65: beyond range 5, within 5 + slop 1
  const float health = U(1).health;
  for (int t = 0; t < 16; ++t) env_->TickForTest();
  EXPECT_LT(U(1).health, health) << "fired again";
  EXPECT_FLOAT_EQ(U(0).x, 10) << "without stepping closer";
}

// Acquisition runs edge to edge like every SC2 range: an idle marine picks up a marine 5.7 from
// its centre (5 + both radii = 5.75), which the old centre-to-edge scan (5.375) missed.
TEST_F(MechanicsTest, IdleEnemyAcquiresEdgeToEdge) {
  Build(UnitType::kMarine, 1, UnitType::kMarine, 1);
  Place(0, 10, 10);
  Place(1, 15.7f, 10);
  Step({kStop});
  EXPECT_EQ(U(1).target, 0);
  EXPECT_LT(U(0).health, 45);
  Build(UnitType::kMarine, 1, UnitType::kMarine, 1);
  Place(0, 10, 10);
  Place(1, 15.9f, 10);
  Step({kStop});
  EXPECT_EQ(U(1).target, -1) << "beyond 5.75: out of acquisition range";
}

// The idle neighbours of an attacked unit join the fight (SC2's units answer a friend's attacker
// they can see), though the attacker stands beyond their own acquisition range.
TEST_F(MechanicsTest, IdleNeighboursAnswerAnAttackOnAFriend) {
  Build(UnitType::kMarine, 1, UnitType::kMarine, 3);
  Place(0, 14.3f, 10);
  Place(1, 20, 10);      // the victim: 5.7 from the agent
  Place(2, 21, 10.5f);   // 6.72 from the agent
  Place(3, 21.5f, 9.0f);  // 7.27 from the agent
  Step({kFirstTargetAction});
  Step({kFirstTargetAction});
  EXPECT_EQ(U(1).target, 0);
  EXPECT_EQ(U(2).target, 0) << "a neighbour answers";
  EXPECT_EQ(U(3).target, 0) << "a neighbour answers";
}

// A unit gives up a chase once the runner stops fighting and gets away: an agent hits an idle
// enemy and then runs; the enemy follows for a few seconds at most, never across the map (the
// old AI chased its last attacker at any distance, forever).
TEST_F(MechanicsTest, AChaseEndsWhenTheTargetRunsAway) {
  Build(UnitType::kMarine, 1, UnitType::kMarine, 1);
  Place(0, 24, 10);
  Place(1, 29.7f, 10);
  U(1).health = 1000;  // survives the hits: only its chase matters
  Step({kFirstTargetAction});
  ASSERT_EQ(U(1).target, 0);
  U(0).health = 1000;
  for (int step = 0; step < 16; ++step) Step({kMoveWest});
  EXPECT_EQ(U(1).target, -1);
  EXPECT_GT(U(1).x, 22.0f) << "the chase ended within a few seconds";
  EXPECT_LT(U(0).x, 12.0f);
}

// Collisions as SC2 resolves them at this level: enemies block and are never pushed by the other
// side; friends push friends that are idle or moving, but a friend that stands attacking holds its
// ground and the mover yields.
TEST_F(MechanicsTest, EnemiesBlockAndAttackingFriendsHoldTheirGround) {
  // An agent walks straight into an enemy that is busy shooting another agent.
  Build(UnitType::kMarine, 2, UnitType::kMarine, 1);
  Place(0, 12, 16);  // the enemy's target
  Place(1, 8, 10);   // walks east into the enemy
  Place(2, 12 + 5.7f, 10 + 0.0f);
  U(2).target = 0;
  U(0).health = U(1).health = 1000;
  const float ex = U(2).x, ey = U(2).y;
  for (int step = 0; step < 10; ++step) Step({kStop, kMoveEast});
  EXPECT_NEAR(U(2).x, ex, 1e-4) << "the enemy is not pushed";
  EXPECT_NEAR(U(2).y, ey, 1e-4);
  EXPECT_LT(U(1).x, ex) << "the agent did not walk through it";

  // An idle friend is pushed aside by a walking one.
  Build(UnitType::kMarine, 2, UnitType::kMarine, 1);
  Place(0, 10, 10);
  Place(1, 8.5f, 10);
  Place(2, 28, 28);
  for (int step = 0; step < 3; ++step) Step({kStop, kMoveEast});
  EXPECT_GT(std::hypot(U(0).x - 10, U(0).y - 10), 0.3f) << "the idle friend yields";

  // A friend that stands attacking is not.
  Build(UnitType::kMarine, 2, UnitType::kMarine, 1);
  Place(0, 10, 10);
  Place(1, 8.5f, 10);
  Place(2, 10 + 5.5f, 10);  // in range of agent 0
  U(2).health = 1000;
  U(0).health = U(1).health = 1000;
  for (int step = 0; step < 3; ++step) Step({kFirstTargetAction, kMoveEast});
  EXPECT_NEAR(U(0).x, 10, 1e-4) << "the attacking friend holds";
  EXPECT_NEAR(U(0).y, 10, 1e-4);
}

TEST_F(MechanicsTest, ShieldsRegenerateAfterTenSecondsAndZergRegenerates) {
  Build(UnitType::kStalker, 1, UnitType::kZergling, 1);
  U(0).shield = 40;
  U(0).since_damage = 0;
  U(1).health = 20;
  for (int t = 0; t < 16 * 9; ++t) env_->TickForTest();
  EXPECT_FLOAT_EQ(U(0).shield, 40) << "no regeneration within the 10 s delay";
  EXPECT_NEAR(U(1).health, 20 + 0.2734f * 9, 1e-3);
  for (int t = 0; t < 16 * 2; ++t) env_->TickForTest();
  EXPECT_NEAR(U(0).shield, 40 + 2 * 1.0f, 0.2f) << "2 per second after the delay";
}

TEST(CombatTest, UnitsDoNotOverlapAfterASteps) {
  for (const char* name : {"27m_vs_30m", "corridor", "bane_vs_bane", "3s5z_vs_3s6z"}) {
    SCOPED_TRACE(name);
    auto env = Make(name);
    env->Reset();
    Rng rng(4);
    for (int step = 0; step < 60 && !env->needs_reset(); ++step) {
      std::vector<uint8_t> avail = env->AvailActions();
      std::vector<int32_t> actions(env->n_agents());
      const int n_actions = env->spec().n_actions;
      for (int i = 0; i < env->n_agents(); ++i) {
        // Attack when possible, else walk east: crowds form.
        actions[i] = avail[i * n_actions] ? kNoOp : kStop;
        for (int a = kFirstTargetAction; a < n_actions; ++a) {
          if (avail[i * n_actions + a]) actions[i] = a;
        }
        if (actions[i] == kStop && avail[i * n_actions + kMoveEast]) actions[i] = kMoveEast;
      }
      ASSERT_TRUE(env->Step(actions).ok());
      float worst = 0;
      auto units = env->units();
      for (size_t i = 0; i < units.size(); ++i) {
        for (size_t j = i + 1; j < units.size(); ++j) {
          const Unit &a = units[i], &b = units[j];
          if (!a.alive || !b.alive || a.stats->air != b.stats->air) continue;
          if (a.stats->cliff_walker != b.stats->cliff_walker) continue;
          const float rr = a.stats->radius + b.stats->radius;
          const float o = (rr - std::hypot(a.x - b.x, a.y - b.y)) / rr;
          if (o > 0.15f) {
            ADD_FAILURE() << i << " " << a.stats->name << " (" << a.x << "," << a.y << ") " << j
                          << " " << b.stats->name << " (" << b.x << "," << b.y << ")";
          }
          worst = std::max(worst, o);
        }
      }
      EXPECT_LT(worst, 0.15f) << "step " << step;
      for (size_t i = 0; i < units.size(); ++i) {
        if (units[i].alive) {
          EXPECT_TRUE(env->PathableFor(i, units[i].x, units[i].y))
              << "unit " << i << " at " << units[i].x << "," << units[i].y;
        }
      }
    }
  }
}

TEST(CombatTest, MoveMaskFollowsThePathingGrid) {
  auto env = Make("corridor");
  env->Reset();
  Unit& z = env->mutable_units()[0];
  z.x = 2.5f;  // room's west wall is at x = 2
  z.y = 5.5f;
  std::vector<uint8_t> avail = env->AvailActions();
  EXPECT_EQ(avail[kMoveWest], 0);
  EXPECT_EQ(avail[kMoveEast], 1);
  EXPECT_EQ(avail[kMoveNorth], 1);
  std::vector<float> obs = env->Observations();
  EXPECT_EQ(obs[3], 0.0f) << "move feature west copies the mask";
  EXPECT_EQ(obs[2], 1.0f);
}

TEST(CombatTest, ZerglingsFindTheirWayAroundTheRavineRidge) {
  // 2c_vs_64zg: the zerglings spawn south of an unpathable ridge and must walk around it.
  auto env = Make("2c_vs_64zg");
  env->Reset();
  float start = 0;
  for (int i = 0; i < 2; ++i) start += env->units()[i].health + env->units()[i].shield;
  for (int step = 0; step < 40 && !env->needs_reset(); ++step) {
    std::vector<int32_t> actions(2);
    for (int i = 0; i < 2; ++i) actions[i] = env->units()[i].alive ? kStop : kNoOp;
    ASSERT_TRUE(env->Step(actions).ok());
  }
  float now = 0;
  for (int i = 0; i < 2; ++i) now += env->units()[i].health + env->units()[i].shield;
  EXPECT_LT(now, start) << "the zerglings reached the colossi";
}

TEST(CombatTest, CorridorZerglingsReachTheZealots) {
  auto env = Make("corridor");
  env->Reset();
  int steps = 0;
  while (!env->needs_reset() && steps < 200) {
    std::vector<int32_t> actions(6);
    for (int i = 0; i < 6; ++i) actions[i] = env->units()[i].alive ? kStop : kNoOp;
    ASSERT_TRUE(env->Step(actions).ok());
    ++steps;
  }
  EXPECT_TRUE(env->needs_reset()) << "standing zealots are overrun";
}

// ---------------------------------------------------------------------------------------------
// Layout, options, reward, frames.

TEST(CombatLayoutTest, ObservationAndStateFollowSmacV1) {
  auto env = Make("3m");
  env->Reset();
  auto u = env->mutable_units();
  // Agent 0 at (10, 16); enemy 0 at (14, 19): distance 5 (visible, attackable); others far.
  u[0].x = 10, u[0].y = 16;
  u[1].x = 2, u[1].y = 10;
  u[2].x = 10, u[2].y = 20;
  u[2].health = 22.5f;
  u[3].x = 14, u[3].y = 19;
  u[4].x = 30, u[4].y = 10;
  u[5].x = 30, u[5].y = 22;
  std::vector<float> obs = env->Observations();
  const EnvironmentSpec& s = env->spec();
  ASSERT_EQ(s.obs_feature_names[4], "enemy_0/attackable");
  EXPECT_EQ(obs[4], 1.0f);
  EXPECT_FLOAT_EQ(obs[5], 5.0f / 9);
  EXPECT_FLOAT_EQ(obs[6], 4.0f / 9);
  EXPECT_FLOAT_EQ(obs[7], 3.0f / 9);
  EXPECT_FLOAT_EQ(obs[8], 1.0f);
  EXPECT_EQ(obs[9], 0.0f) << "enemy 1 out of sight";
  // Allies: agent 1 (out of sight, 10 away), agent 2 (4 away, half health).
  ASSERT_EQ(s.obs_feature_names[19], "ally_0/visible");
  EXPECT_EQ(obs[19], 0.0f);
  EXPECT_EQ(obs[24], 1.0f);
  EXPECT_FLOAT_EQ(obs[25], 4.0f / 9);
  EXPECT_FLOAT_EQ(obs[28], 0.5f);
  EXPECT_EQ(s.obs_feature_names[29], "own/health");
  EXPECT_FLOAT_EQ(obs[29], 1.0f);
  std::vector<float> state = env->State();
  EXPECT_EQ(s.state_feature_names[2], "ally_0/x");
  EXPECT_FLOAT_EQ(state[2], (10 - 16) / 32.0f);
  EXPECT_FLOAT_EQ(state[3], 0.0f);
  EXPECT_EQ(s.state_feature_names[12], "enemy_0/health");
  EXPECT_FLOAT_EQ(state[13], (14 - 16) / 32.0f);
  EXPECT_EQ(s.unit_dim, 4);
}

TEST(CombatLayoutTest, StalkersAndZealotsUseSmacsEnemyTypeTable) {
  auto env = Make("2s3z");
  const EnvironmentSpec& s = env->spec();
  EXPECT_EQ(s.obs_feature_names[4 + 6], "enemy_0/type_zealot");  // SMAC's enemy order
  EXPECT_EQ(s.state_feature_names[5], "ally_0/type_stalker");
  env->Reset();
  EXPECT_EQ(env->units()[0].type, UnitType::kStalker) << "agents sorted by type";
  EXPECT_EQ(env->units()[2].type, UnitType::kZealot);
}

TEST(CombatOptionsTest, SightZeroHidesEveryOtherUnit) {
  auto env = Make("5m_vs_6m", {{"sight_range", "0"}});
  env->Reset();
  auto u = env->mutable_units();
  u[5].x = u[0].x + 1;  // an enemy right beside agent 0
  u[5].y = u[0].y;
  std::vector<float> obs = env->Observations();
  const int obs_size = env->spec().obs_size;
  for (int f = 4; f < obs_size - 1; ++f) EXPECT_EQ(obs[f], 0.0f) << f;
  EXPECT_EQ(obs[obs_size - 1], 1.0f) << "own health";
}

TEST(CombatOptionsTest, OptionalFeaturesChangeTheSizes) {
  auto base = Make("5m_vs_6m");
  auto more = Make("5m_vs_6m", {{"obs_last_action", "true"},
                                {"obs_own_pos", "true"},
                                {"obs_timestep_number", "1"},
                                {"state_last_action", "false"},
                                {"state_timestep_number", "true"},
                                {"episode_limit", "99"}});
  ASSERT_NE(more, nullptr);
  EXPECT_EQ(more->spec().obs_size, 55 + 4 * 12 + 2 + 1);
  EXPECT_EQ(more->spec().state_size, 98 - 5 * 12 + 1);
  EXPECT_EQ(more->spec().episode_limit, 99);
  more->Reset();
  ASSERT_TRUE(more->Step({1, 1, 1, 1, 1}).ok());
  std::vector<float> obs = more->Observations();
  const auto& names = more->spec().obs_feature_names;
  for (size_t f = 0; f < names.size(); ++f) {
    if (names[f] == "ally_0/last_action_stop") {
      EXPECT_EQ(obs[f], 1.0f);
    }
    if (names[f] == "own/timestep") {
      EXPECT_FLOAT_EQ(obs[f], 1.0f / 99);
    }
  }
}

// SMAC's obs_all_health, obs_own_health, obs_pathing_grid and obs_instead_of_state, with their
// sizes from starcraft2.py's formulas (3s5z_vs_3s6z: Protoss, so health and shield go together).
TEST(CombatOptionsTest, SmacObservationOptions) {
  auto base = Make("3s5z_vs_3s6z");
  ASSERT_EQ(base->spec().obs_size, 136);
  auto no_health = Make("3s5z_vs_3s6z", {{"obs_all_health", "false"}, {"obs_own_health", "false"}});
  ASSERT_NE(no_health, nullptr);
  // 9 enemies and 7 allies lose health + shield (2 each), the agent its own 2.
  EXPECT_EQ(no_health->spec().obs_size, 136 - 9 * 2 - 7 * 2 - 2);
  EXPECT_EQ(no_health->spec().state_size, 230) << "the state keeps its health";

  auto pathing = Make("corridor", {{"obs_pathing_grid", "true"}});
  ASSERT_NE(pathing, nullptr);
  EXPECT_EQ(pathing->spec().obs_size, 156 + 8);
  pathing->Reset();
  // Put agent 0 where its points differ: 4 east of it is a wall, 4 west pathable.
  const PathingGrid& g = pathing->scenario().ground;
  int cx = -1, cy = -1;
  for (int y = 4; y < kMapSize - 4 && cx < 0; ++y) {
    for (int x = 4; x < kMapSize - 4; ++x) {
      if (g.Pathable(x, y) && !g.Pathable(x + 4, y) && g.Pathable(x - 4, y)) {
        cx = x, cy = y;
        break;
      }
    }
  }
  ASSERT_GE(cx, 0);
  pathing->mutable_units()[0].x = cx + 0.5f;
  pathing->mutable_units()[0].y = cy + 0.5f;
  std::vector<float> obs = pathing->Observations();
  const auto& names = pathing->spec().obs_feature_names;
  ASSERT_EQ(names[4], "pathing/n4");
  EXPECT_EQ(obs[4 + 2], 0.0f) << names[6];
  EXPECT_EQ(obs[4 + 3], 1.0f) << names[7];
  EXPECT_EQ(obs[4 + 0], g.Pathable(cx, cy + 4) ? 1.0f : 0.0f);
  EXPECT_EQ(obs[4 + 4], g.Pathable(cx + 2, cy + 2) ? 1.0f : 0.0f);

  auto joined = Make("5m_vs_6m", {{"obs_instead_of_state", "true"}});
  ASSERT_NE(joined, nullptr);
  EXPECT_EQ(joined->spec().state_size, 5 * 55);
  joined->Reset();
  EXPECT_EQ(joined->State(), joined->Observations());
  EXPECT_EQ(joined->spec().state_feature_names[55], "agent_1/move/north");

  auto bad = MakeCombatEnv(**FindCombatScenario("3m"),
                           Options({{"obs_terrain_height", "true"}}), 1);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("terrain heights"), std::string::npos);
}

TEST(CombatOptionsTest, BadValuesNameTheOptionAndTheAcceptedValues) {
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"sight_range", "-1"},    {"shoot_range", "far"},     {"episode_limit", "0"},
      {"reward_sparse", "yes"}, {"reward_scale_rate", "0"}, {"obs_last_action", "2"},
  };
  for (const auto& [key, value] : bad) {
    auto env = MakeEnvironment("combat/3m", Options({{key, value}}), 1);
    ASSERT_FALSE(env.ok()) << key;
    EXPECT_EQ(env.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(env.status().message().find(key), std::string::npos) << env.status();
    EXPECT_NE(env.status().message().find("accepted"), std::string::npos) << env.status();
  }
  auto unknown = MakeEnvironment("combat/3m", Options({{"n_units", "4"}}), 1);
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  auto start =
      MakeEnvironment("combat/protoss_5_vs_5", Options({{"start_positions", "random"}}), 1);
  EXPECT_EQ(start.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(start.status().message().find("surrounded"), std::string::npos);
}

TEST(CombatRewardTest, KillsDamageAndWinAreScaledAsSmac) {
  auto env = Make("3m");
  env->Reset();
  auto u = env->mutable_units();
  // Enemy 0 beside agent 0 with 1 HP; the other enemies already dead.
  u[3].x = u[0].x + 1;
  u[3].y = u[0].y;
  u[3].health = 1;
  for (int k : {4, 5}) {
    u[k].health = 0;
    u[k].alive = false;
    u[k].death_counted = true;
  }
  auto r = env->Step({kFirstTargetAction, kStop, kStop});
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->terminated);
  EXPECT_TRUE(r->info.Won(env->spec()));
  EXPECT_EQ(r->info.Value(env->spec(), "dead_enemies"), 3);
  EXPECT_NEAR(r->reward, (1 + 10 + 200) / (365.0f / 20), 1e-4);
}

TEST(CombatRewardTest, MedivacLeftAloneLoses) {
  auto env = Make("MMM");
  env->Reset();
  auto u = env->mutable_units();
  for (int k = 10; k < 20; ++k) {
    if (u[k].type == UnitType::kMedivac) continue;
    u[k].health = 0;
  }
  auto r = env->Step(std::vector<int32_t>(10, kStop));
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->info.Won(env->spec()))
      << "SMAC's MMM rule: an enemy with only a medivac has lost";
}

// SMAC checks only_medivac_left before the draw: on MMM maps both sides dead is a defeat (a
// draw on other maps).
TEST(CombatRewardTest, BothSidesDeadIsADefeatOnMmmAndADrawElsewhere) {
  for (const char* map : {"MMM", "3m"}) {
    float rewards[2];
    for (int defeat = 0; defeat < 2; ++defeat) {
      auto env = Make(map, {{"reward_defeat", defeat ? "-100" : "0"}, {"reward_scale", "false"}});
      env->Reset();
      for (Unit& u : env->mutable_units()) u.health = 0;
      auto r = env->Step(std::vector<int32_t>(env->n_agents(), kStop));
      ASSERT_TRUE(r.ok()) << r.status();
      EXPECT_TRUE(r->terminated);
      EXPECT_FALSE(r->info.Won(env->spec()));
      rewards[defeat] = r->reward;
    }
    // The defeat reward is paid on a defeat only.
    EXPECT_FLOAT_EQ(rewards[1] - rewards[0], std::string(map) == "MMM" ? -100.0f : 0.0f) << map;
  }
}

// A marauder ordered onto the enemy medivac (SMAC's mask offers it) keeps its previous order, as
// SC2 rejects an attack the weapon cannot make.
TEST(CombatTest, AnAttackTheWeaponCannotMakeKeepsThePreviousOrder) {
  auto env = Make("MMM");
  env->Reset();
  const int n = env->n_agents();
  auto u = env->mutable_units();
  int marauder = -1, enemy_medivac = -1;
  for (int i = 0; i < static_cast<int>(u.size()); ++i) {
    if (i < n && u[i].type == UnitType::kMarauder && marauder < 0) marauder = i;
    if (i >= n && u[i].type == UnitType::kMedivac) enemy_medivac = i - n;
  }
  ASSERT_GE(marauder, 0);
  ASSERT_GE(enemy_medivac, 0);
  std::vector<int32_t> actions(n, kStop);
  actions[marauder] = kMoveNorth;
  ASSERT_TRUE(env->Step(actions).ok());
  const float y = u[marauder].y;
  u[n + enemy_medivac].x = u[marauder].x + 3;  // within shoot range: the mask offers it
  u[n + enemy_medivac].y = u[marauder].y;
  actions[marauder] = kFirstTargetAction + enemy_medivac;
  ASSERT_TRUE(env->Step(actions).ok());
  EXPECT_GT(u[marauder].y, y + 0.5f) << "still walking north";
  EXPECT_EQ(u[marauder].target, -1);
}

TEST(CombatFrameTest, FrameHoldsEveryUnitWithItsTarget) {
  auto env = Make("3m");
  env->Reset();
  auto u = env->mutable_units();
  u[3].x = u[0].x + 4;
  u[3].y = u[0].y;
  ASSERT_TRUE(env->Step({kFirstTargetAction, kStop, kStop}).ok());
  std::optional<Frame> frame = env->CurrentFrame();
  ASSERT_TRUE(frame.has_value());
  ASSERT_EQ(frame->units.size(), 6u);
  EXPECT_EQ(frame->episode_step, 1);
  EXPECT_EQ(frame->units[0].team, 0);
  EXPECT_EQ(frame->units[3].team, 1);
  EXPECT_EQ(frame->units[0].unit_type, "marine");
  EXPECT_EQ(frame->units[0].target, 3);
  EXPECT_FLOAT_EQ(frame->units[0].health_max, 45);
  EXPECT_FLOAT_EQ(frame->map_width, 32);
}

TEST(CombatGeneratedTest, TeamsAreDrawnFromTheRaceAndEnemiesCopyThem) {
  auto env = Make("terran_10_vs_11", {}, 3);
  int medivacs = 0;
  for (int episode = 0; episode < 30; ++episode) {
    env->Reset();
    auto u = env->units();
    int team_medivacs = 0;
    std::map<UnitType, int> allies, enemies;
    for (int i = 0; i < 10; ++i) {
      allies[u[i].type]++;
      team_medivacs += u[i].type == UnitType::kMedivac;
      EXPECT_TRUE(u[i].type == UnitType::kMarine || u[i].type == UnitType::kMarauder ||
                  u[i].type == UnitType::kMedivac);
    }
    for (int k = 0; k < 11; ++k) enemies[u[10 + k].type]++;
    EXPECT_LT(team_medivacs, 10);
    medivacs += team_medivacs;
    int copied = 0;  // every allied type count is matched by the enemy
    for (auto [t, n] : allies) copied += std::min(n, enemies[t]);
    EXPECT_EQ(copied, 10);
  }
  EXPECT_GT(medivacs, 0);
}

TEST(CombatGeneratedTest, ReflectStartsMirrorTheTeams) {
  auto env = Make("protoss_5_vs_5", {{"start_positions", "reflect"}}, 2);
  env->Reset();
  for (int i = 0; i < 5; ++i) {
    EXPECT_LT(env->units()[i].x, 16.5f);
    EXPECT_GT(env->units()[5 + i].x, 15.5f);
  }
  auto surrounded = Make("zerg_5_vs_5", {{"start_positions", "surrounded"}}, 2);
  surrounded->Reset();
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(surrounded->units()[i].x, 16, 2.0f);
    EXPECT_NEAR(surrounded->units()[i].y, 16, 2.0f);
  }
}

TEST(CombatGeneratedTest, SizesFollowTheUnitOptions) {
  auto env = Make("protoss_5_vs_5", {{"n_units", "3"}, {"n_enemies", "4"}});
  ASSERT_NE(env, nullptr);
  EXPECT_EQ(env->spec().n_agents, 3);
  EXPECT_EQ(env->spec().n_actions, 10);
  EXPECT_EQ(env->spec().obs_size, 4 + 4 * 9 + 2 * 9 + 7);
  // SMACv2 per-unit ranges: a zealot's mask range is 2, a stalker's 6.
  env->Reset();
  for (const Unit& u : env->units()) {
    if (u.type == UnitType::kZealot) {
      EXPECT_FLOAT_EQ(u.shoot, 2);
    }
    if (u.type == UnitType::kStalker) {
      EXPECT_FLOAT_EQ(u.shoot, 6);
      EXPECT_FLOAT_EQ(u.sight, 10);
    }
  }
}

TEST(CombatTest, SeedsGiveDifferentButReproducibleEpisodes) {
  auto a = Make("protoss_5_vs_5", {}, 1), b = Make("protoss_5_vs_5", {}, 2);
  a->Reset();
  b->Reset();
  EXPECT_NE(a->State(), b->State());
  a->Reset(2);
  EXPECT_EQ(a->State(), b->State());
}

TEST(CombatOptionsTest, ContinuingEpisodeFlagsTheTimeLimit) {
  for (const char* continuing : {"true", "false"}) {
    auto env = Make("3m", {{"continuing_episode", continuing}, {"episode_limit", "2"}});
    env->Reset();
    ASSERT_TRUE(env->Step({kStop, kStop, kStop}).ok());
    auto r = env->Step({kStop, kStop, kStop});
    ASSERT_TRUE(r.ok());
    EXPECT_TRUE(r->truncated);
    EXPECT_TRUE(r->terminated);  // SMAC: terminated at the limit either way
    EXPECT_EQ(r->info.episode_limit, std::string(continuing) == "true");
  }
}

TEST(CombatRewardTest, SparseAndNegativeRewards) {
  auto sparse = Make("3m", {{"reward_sparse", "true"}, {"reward_scale", "false"}});
  sparse->Reset();
  auto u = sparse->mutable_units();
  u[3].x = u[0].x + 1;
  u[3].y = u[0].y;
  u[3].health = 1;
  auto r = sparse->Step({kFirstTargetAction, kStop, kStop});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->reward, 0.0f) << "no reward before the end";

  // With reward_only_positive off, damage taken counts against the team.
  auto dense = Make("3m", {{"reward_only_positive", "false"}, {"reward_scale", "false"}});
  dense->Reset();
  auto v = dense->mutable_units();
  v[3].x = v[0].x + 1;  // enemy 0 beside the stopped agents shoots one of them
  v[3].y = v[0].y;
  r = dense->Step({kStop, kStop, kStop});
  ASSERT_TRUE(r.ok());
  EXPECT_LT(r->reward, 0.0f);
  float taken = 0;
  for (int i = 0; i < 3; ++i) taken += 45 - dense->units()[i].health;
  EXPECT_GT(taken, 0);
  EXPECT_FLOAT_EQ(r->reward, -0.5f * taken);
}

TEST(CombatTest, EveryScenarioStartsOnPathableCellsWithoutOverlap) {
  for (const CombatScenario& scenario : CombatScenarios()) {
    SCOPED_TRACE(scenario.name);
    auto env = MakeCombatEnv(scenario, EnvironmentOptions(), 1);
    ASSERT_TRUE(env.ok());
    for (int episode = 0; episode < 2; ++episode) {
      (*env)->Reset();
      auto units = (*env)->units();
      for (size_t i = 0; i < units.size(); ++i) {
        EXPECT_TRUE((*env)->PathableFor(i, units[i].x, units[i].y)) << units[i].stats->name;
        for (size_t j = i + 1; j < units.size(); ++j) {
          const Unit &a = units[i], &b = units[j];
          if (a.stats->air != b.stats->air || a.stats->cliff_walker != b.stats->cliff_walker) {
            continue;
          }
          const float rr = a.stats->radius + b.stats->radius;
          EXPECT_GT(std::hypot(a.x - b.x, a.y - b.y), 0.9f * rr) << i << " " << j;
        }
      }
    }
  }
}

TEST(CombatRewardTest, MaxRewardIsFixedByTheCreationSeed) {
  auto a = Make("protoss_10_vs_11", {}, 4), b = Make("protoss_10_vs_11", {}, 4);
  const float scale = a->max_reward();
  for (int episode = 0; episode < 3; ++episode) a->Reset();
  EXPECT_EQ(a->max_reward(), scale) << "fixed for the environment's life";
  b->Reset(123);
  EXPECT_EQ(b->max_reward(), scale) << "independent of the episodes played";
  EXPECT_GE(scale, 10 * 11 + 200 + 11 * 150);  // the smallest protoss team: all zealots
}

TEST_F(MechanicsTest, EnemiesPreferMedivacsWithinScanRange) {
  scenario_ = Duel(UnitType::kMarine, 1, UnitType::kMarine, 1);
  scenario_.groups = {{true, UnitType::kMarine, 1, 4, 4},
                      {true, UnitType::kMedivac, 1, 6, 4},
                      {false, UnitType::kMarauder, 1, 28, 28},
                      {false, UnitType::kMarine, 1, 28, 20}};
  auto env = MakeCombatEnv(scenario_, EnvironmentOptions(), 1);
  ASSERT_TRUE(env.ok());
  env_ = std::move(env).value();
  env_->Reset();
  Place(0, 10, 10);     // allied marine: 2 from the enemy marine
  Place(1, 10, 15.5f);  // allied medivac: 3.5 from the enemy marine, within its scan range
  Place(2, 14, 13.5f);  // enemy marauder: cannot hit air
  Place(3, 10, 12);     // enemy marine
  env_->TickForTest();
  EXPECT_EQ(U(3).target, 1) << "the marine goes for the medivac";
  EXPECT_EQ(U(2).target, 0) << "the marauder cannot: it takes the marine";
}

}  // namespace
}  // namespace cadp::combat
