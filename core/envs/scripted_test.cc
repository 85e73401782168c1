// Scripted policies as sanity checks of whole battles (the simulator is never tuned to a script).
#include "core/envs/scripted.h"

#include "core/envs/combat/combat_env.h"
#include "gtest/gtest.h"

namespace cadp::combat {
namespace {

// A combat scenario reset with seed 1, for tests that place its units by hand; *holder owns it.
CombatEnv* ResetCombat(const std::string& scenario, std::unique_ptr<Environment>* holder) {
  auto made = MakeEnvironment(scenario, EnvironmentOptions(), 1);
  if (!made.ok()) return nullptr;
  *holder = std::move(*made);
  auto* env = dynamic_cast<CombatEnv*>(holder->get());
  if (env != nullptr) env->Reset(1);
  return env;
}

TEST(ScriptedTest, ParsesPolicyNames) {
  EXPECT_EQ(*ParseScriptedPolicy("random"), ScriptedPolicy::kRandom);
  EXPECT_EQ(*ParseScriptedPolicy("focus-fire"), ScriptedPolicy::kFocusFire);
  EXPECT_EQ(*ParseScriptedPolicy("stop"), ScriptedPolicy::kStop);
  EXPECT_EQ(*ParseScriptedPolicy("smac-heuristic"), ScriptedPolicy::kSmacHeuristic);
  EXPECT_EQ(*ParseScriptedPolicy("smac_heuristic"), ScriptedPolicy::kSmacHeuristic);
  EXPECT_EQ(*ParseScriptedPolicy("smac-heuristic-rest"), ScriptedPolicy::kSmacHeuristicRest);
  for (const std::string& name : ScriptedPolicyNames()) {
    EXPECT_TRUE(ParseScriptedPolicy(name).ok()) << name;
  }
  absl::StatusOr<ScriptedPolicy> bad = ParseScriptedPolicy("greedy");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("focus-fire"), std::string::npos);
}

// Focus fire means one target for the team: at first contact (every enemy at full health) each
// agent takes the same enemy, not its own nearest one; a wounded enemy draws every agent.
TEST(ScriptedTest, FocusFireConcentratesOnOneEnemy) {
  std::unique_ptr<Environment> made;
  CombatEnv* env = ResetCombat("combat/3m", &made);
  ASSERT_NE(env, nullptr);
  // Allies in a column at x = 10, enemies at x = 15 in the opposite order, so that each ally's
  // nearest enemy is a different one; every pair is within weapon reach (5.75 centre to centre).
  auto u = env->mutable_units();
  for (int i = 0; i < 3; ++i) {
    u[i].x = 10, u[i].y = 15.0f + i;
    u[3 + i].x = 15, u[3 + i].y = 17.0f - i;
  }
  Rng rng(1);
  auto actions = ScriptedActions(*env, "focus-fire", rng);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ(*actions,
            (std::vector<int32_t>{kFirstTargetAction, kFirstTargetAction, kFirstTargetAction}));
  u[3 + 2].health = 30;  // enemy 2 is wounded
  actions = ScriptedActions(*env, "focus-fire", rng);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ(*actions, (std::vector<int32_t>{kFirstTargetAction + 2, kFirstTargetAction + 2,
                                            kFirstTargetAction + 2}));
  // An enemy the weapon reaches now beats a wounded one that needs walking: move enemy 2 to 5.9
  // from ally 0 (attackable, within shoot range 6, but beyond weapon reach 5.75).
  u[3 + 2].x = 15.9f, u[3 + 2].y = 15;
  actions = ScriptedActions(*env, "focus-fire", rng);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[0], kFirstTargetAction);
}

// In 3m the built-in AI usually shoots first (it reacts every game loop, the script every 0.5 s,
// and it retargets at once when its target dies) and its nearest-target rule also concentrates
// fire, so focus fire wins under half of 3m (docs/environments.md); where concentrating fire
// matters more it wins most battles.
// The bars sit at least 4 binomial standard deviations below the rates measured with seeds 1 and 2
// (3m 0.420 / 0.430 over 200 episodes, sd 0.035; 2s3z 0.725 / 0.685 and MMM 0.630 / 0.590 over
// 200, sd 0.047 at 100 episodes): code built for another CPU rounds differently and plays other
// episodes, and must not fail by chance.
TEST(ScriptedTest, FocusFireWinsSomeOf3mAndMostOf2s3zAndMmm) {
  auto r3 = PlayScriptedEpisodes("combat/3m", EnvironmentOptions(), "focus-fire", 200, 1);
  ASSERT_TRUE(r3.ok()) << r3.status();
  EXPECT_GE(r3->win_rate, 0.28) << "mean_return " << r3->mean_return;
  EXPECT_GT(r3->mean_return, 11.0);
  auto r = PlayScriptedEpisodes("combat/2s3z", EnvironmentOptions(), "focus-fire", 100, 1);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GE(r->win_rate, 0.5) << "mean_return " << r->mean_return;
  r = PlayScriptedEpisodes("combat/MMM", EnvironmentOptions(), "focus-fire", 100, 1);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GE(r->win_rate, 0.4) << "mean_return " << r->mean_return;
}

// SMAC's heuristic (starcraft2.py get_agent_action_heuristic): each agent takes the enemy
// closest to it, unlike focus fire, and keeps it until it dies, even when another enemy comes
// closer or its own target walks out of range (then it follows it).
TEST(ScriptedTest, SmacHeuristicKeepsTheClosestEnemyUntilItDies) {
  std::unique_ptr<Environment> made;
  CombatEnv* env = ResetCombat("combat/3m", &made);
  ASSERT_NE(env, nullptr);
  // As in FocusFireConcentratesOnOneEnemy: ally i's closest enemy is enemy 2 - i.
  auto place = [&] {
    auto u = env->mutable_units();
    for (int i = 0; i < 6; ++i) u[i].health = u[i].health_max;
    for (int i = 0; i < 3; ++i) {
      u[i].x = 10, u[i].y = 15.0f + i;
      u[3 + i].x = 15, u[3 + i].y = 17.0f - i;
    }
  };
  place();
  Rng rng(1);
  ScriptMemory memory;
  auto actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ(*actions, (std::vector<int32_t>{kFirstTargetAction + 2, kFirstTargetAction + 1,
                                            kFirstTargetAction}));
  EXPECT_EQ(memory.targets, (std::vector<int>{2, 1, 0}));
  ASSERT_TRUE(env->Step(*actions).ok());
  // Enemy 0 now stands closest to ally 0 (and attackable); ally 0 stays on enemy 2.
  place();
  auto u = env->mutable_units();
  u[3].x = 11, u[3].y = 15;
  actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[0], kFirstTargetAction + 2);
  // Its target walks out of shoot range (6) to the east: ally 0 follows it rather than shoot
  // enemy 0 beside it (SMAC's attack order at any range; the one move toward it here).
  u[5].x = 20, u[5].y = 15;
  actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[0], kMoveEast);
  EXPECT_EQ(memory.targets[0], 2);
  // The target dies: ally 0 takes the closest living enemy, enemy 0.
  u[5].health = 0, u[5].alive = false;
  actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[0], kFirstTargetAction);
  EXPECT_EQ(memory.targets[0], 0);
  // A new episode forgets the targets (SMAC's reset()).
  env->Reset(2);
  place();
  actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ(memory.targets, (std::vector<int>{2, 1, 0}));
}

// Out of range the unit walks to its target with the available move that points most nearly at
// it; heuristic_rest takes SMAC's move (the larger offset's axis) and stops if the mask has none.
TEST(ScriptedTest, SmacHeuristicApproachesATargetOutOfRange) {
  std::unique_ptr<Environment> made;
  CombatEnv* env = ResetCombat("combat/3m", &made);
  ASSERT_NE(env, nullptr);
  auto u = env->mutable_units();
  u[0].x = 8, u[0].y = 12;
  u[1].x = 4, u[1].y = 4, u[2].x = 4, u[2].y = 6;
  u[3].x = 13, u[3].y = 21;  // closest to ally 0: dx 5, dy 9 (distance 10.3 > 6)
  u[4].x = 28, u[4].y = 28, u[5].x = 28, u[5].y = 26;
  for (const char* policy : {"smac-heuristic", "smac-heuristic-rest"}) {
    Rng rng(1);
    ScriptMemory memory;
    auto actions = ScriptedActions(*env, policy, rng, &memory);
    ASSERT_TRUE(actions.ok()) << actions.status();
    EXPECT_EQ((*actions)[0], kMoveNorth) << policy;
    EXPECT_EQ(memory.targets[0], 0) << policy;
  }
  // A wall one unit north of ally 0 (a pathable cell whose north neighbour is not, east free).
  const PathingGrid& g = env->scenario().ground;
  int cx = -1, cy = -1;
  for (int y = 0; y + 1 < kMapSize && cx < 0; ++y) {
    for (int x = 0; x + 1 < kMapSize; ++x) {
      if (g.Pathable(x, y) && !g.Pathable(x, y + 1) && g.Pathable(x + 1, y)) {
        cx = x, cy = y;
        break;
      }
    }
  }
  ASSERT_GE(cx, 0);
  u[0].x = cx + 0.5f, u[0].y = cy + 0.5f;
  u[3].x = u[0].x + 5, u[3].y = u[0].y + 9;
  Rng rng(1);
  ScriptMemory memory;
  auto actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[0], kMoveEast);
  actions = ScriptedActions(*env, "smac-heuristic-rest", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[0], kStop);
}

// A medivac heals the closest damaged ally that is not a medivac, keeps it until it is healed,
// and stops when nobody needs healing; a marauder passes over the enemy medivac.
TEST(ScriptedTest, SmacHeuristicMedivacHealsTheClosestDamagedAlly) {
  std::unique_ptr<Environment> made;
  CombatEnv* env = ResetCombat("combat/MMM", &made);
  ASSERT_NE(env, nullptr);
  const int n = env->n_agents();
  auto u = env->mutable_units();
  int medivac = -1, marauder = -1, enemy_medivac = -1;
  for (int i = 0; i < static_cast<int>(u.size()); ++i) {
    if (i < n && u[i].type == UnitType::kMedivac) medivac = i;
    if (i < n && u[i].type == UnitType::kMarauder && marauder < 0) marauder = i;
    if (i >= n && u[i].type == UnitType::kMedivac) enemy_medivac = i - n;
  }
  ASSERT_GE(medivac, 0);
  ASSERT_GE(marauder, 0);
  ASSERT_GE(enemy_medivac, 0);
  // Allies in a row at y = 10, x = 2, 4, ..., the medivac above x = 11; enemies far away.
  for (int i = 0; i < n; ++i) u[i].x = 2.0f + 2 * i, u[i].y = 10;
  for (int k = 0; k < env->n_enemies(); ++k) u[n + k].x = 5.0f + 2 * k, u[n + k].y = 28;
  u[medivac].x = 11, u[medivac].y = 12;
  const int near = medivac == 4 ? 5 : 4, far = medivac == 6 ? 7 : 6;  // x 10 or 12, x 14 or 16
  u[near].health = u[near].health_max - 10;
  u[far].health = u[far].health_max - 30;
  Rng rng(1);
  ScriptMemory memory;
  auto actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[medivac], kFirstTargetAction + near);
  ASSERT_TRUE(env->Step(*actions).ok());
  u[near].health = u[near].health_max - 5;
  u[far].x = u[medivac].x, u[far].y = u[medivac].y - 1;  // now the closest damaged ally
  actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[medivac], kFirstTargetAction + near);
  u[near].health = u[near].health_max;  // healed: the next one
  actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[medivac], kFirstTargetAction + far);
  for (int i = 0; i < n; ++i) u[i].health = u[i].health_max;
  actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_EQ((*actions)[medivac], kStop);
  // The enemy medivac right beside a marauder whose target just died: it takes the next closest.
  ASSERT_GE(memory.targets[marauder], 0);
  Unit& old = u[n + memory.targets[marauder]];
  old.health = 0, old.alive = false;
  u[n + enemy_medivac].x = u[marauder].x, u[n + enemy_medivac].y = u[marauder].y + 1;
  actions = ScriptedActions(*env, "smac-heuristic", rng, &memory);
  ASSERT_TRUE(actions.ok()) << actions.status();
  EXPECT_NE(memory.targets[marauder], enemy_medivac);
  EXPECT_GE(memory.targets[marauder], 0);
}

TEST(ScriptedTest, SmacHeuristicNeedsAMemoryAndACombatEnvironment) {
  auto made = MakeEnvironment("combat/3m", EnvironmentOptions(), 1);
  ASSERT_TRUE(made.ok());
  (*made)->Reset();
  Rng rng(1);
  EXPECT_EQ(ScriptedActions(**made, "smac-heuristic", rng).status().code(),
            absl::StatusCode::kInvalidArgument);
  auto matrix = MakeEnvironment("matrix/climbing", EnvironmentOptions(), 1);
  ASSERT_TRUE(matrix.ok());
  (*matrix)->Reset();
  ScriptMemory memory;
  EXPECT_EQ(ScriptedActions(**matrix, "smac-heuristic", rng, &memory).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Each agent on its own closest enemy splits the fire, so SMAC's heuristic wins less than focus
// fire on MMM (docs/environments.md); on 3m it wins more, since its agents keep shooting the
// target they started on while the built-in AI answers attackers first and spreads its fire. Bars
// at least 4 binomial standard deviations below the rates measured with seeds 1 and 2 over 200
// episodes (3m 0.670 / 0.655, sd 0.033; MMM 0.355 / 0.330, sd 0.048 at 100 episodes), as in the
// focus-fire test above.
TEST(ScriptedTest, SmacHeuristicWinsMostOf3mAndSomeOfMmm) {
  auto r = PlayScriptedEpisodes("combat/3m", EnvironmentOptions(), "smac-heuristic", 200, 1);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GE(r->win_rate, 0.5) << "mean_return " << r->mean_return;
  EXPECT_GT(r->mean_return, 12.0);
  r = PlayScriptedEpisodes("combat/MMM", EnvironmentOptions(), "smac-heuristic", 100, 1);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GE(r->win_rate, 0.15) << "mean_return " << r->mean_return;
}

TEST(ScriptedTest, RandomAlmostNeverWins3m) {
  auto r = PlayScriptedEpisodes("combat/3m", EnvironmentOptions(), "random", 40, 1);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LE(r->win_rate, 0.1);
}

TEST(ScriptedTest, StopLoses3m) {
  auto r = PlayScriptedEpisodes("combat/3m", EnvironmentOptions(), "stop", 5, 1);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->wins, 0);
  EXPECT_LT(r->mean_length, 60);  // lost before the time limit
  EXPECT_EQ(r->mean_return, 0);   // no damage dealt
}

TEST(ScriptedTest, RandomAlmostNeverWins5mVs6m) {
  auto r = PlayScriptedEpisodes("combat/5m_vs_6m", EnvironmentOptions(), "random", 20, 2);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LE(r->win_rate, 0.1);
}

TEST(ScriptedTest, FocusFireNeedsACombatEnvironment) {
  auto env = MakeEnvironment("matrix/climbing", EnvironmentOptions(), 1);
  ASSERT_TRUE(env.ok());
  (*env)->Reset();
  Rng rng(1);
  EXPECT_EQ(ScriptedActions(**env, "focus-fire", rng).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(ScriptedActions(**env, "random", rng).ok());
}

TEST(ScriptedTest, RecordsOneFramePerStepOfAnEpisode) {
  auto env = MakeEnvironment("combat/3m", EnvironmentOptions(), 1);
  ASSERT_TRUE(env.ok());
  auto frames = RecordScriptedEpisode(**env, "focus-fire", 3);
  ASSERT_TRUE(frames.ok()) << frames.status();
  ASSERT_GE(frames->size(), 2u);
  EXPECT_EQ(frames->front().episode_step, 0);
  EXPECT_EQ(static_cast<int>(frames->size()) - 1, frames->back().episode_step);
  EXPECT_EQ(frames->front().units.size(), 6u);
  bool someone_attacked = false;
  for (const Frame& f : *frames) {
    for (const UnitFrame& u : f.units) someone_attacked = someone_attacked || u.target >= 0;
  }
  EXPECT_TRUE(someone_attacked);
  auto matrix = MakeEnvironment("matrix/climbing", EnvironmentOptions(), 1);
  ASSERT_TRUE(matrix.ok());
  EXPECT_EQ(RecordScriptedEpisode(**matrix, "random", 1).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace cadp::combat
