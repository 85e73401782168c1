// Combat scenarios: SMAC v1's maps and SMACv2-style generated battles, as data.
//
// A CombatScenario says who fights where: the unit groups and their spawn points, the races (which
// decide the shield features), the unit-type one-hot tables, the enemy's standing order, the
// pathable cells, and the episode limit. CombatEnv (combat_env.h) runs one. The SMAC v1 maps are
// read from the decoded .SC2Map files (reference/smac-like-sim.md section 2.1); generated ones
// (protoss_5_vs_5, ...) draw their teams and start positions at every reset as SMACv2 does (2.4).
//
// Thread-safety: the scenario tables are immutable after construction; safe for concurrent use.
#ifndef CADP_CORE_ENVS_COMBAT_SCENARIOS_H_
#define CADP_CORE_ENVS_COMBAT_SCENARIOS_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/envs/combat/units.h"

namespace cadp::combat {

inline constexpr int kMapSize = 32;  // every SMAC map is 32 x 32 map units

// Pathable cells of a 32 x 32 map (cell (cx, cy) covers [cx, cx+1) x [cy, cy+1)).
struct PathingGrid {
  std::array<uint8_t, kMapSize * kMapSize> cells{};
  // True when every straight segment between pathable points stays pathable (lets movement skip
  // path finding).
  bool convex = true;

  bool Pathable(int cx, int cy) const {
    return cx >= 0 && cy >= 0 && cx < kMapSize && cy < kMapSize && cells[cy * kMapSize + cx];
  }
  bool PathableAt(float x, float y) const {
    return x >= 0 && y >= 0 && Pathable(static_cast<int>(x), static_cast<int>(y));
  }
  void Set(int x0, int x1, int y0, int y1, bool value);  // cells [x0, x1) x [y0, y1)
};

// A group of identical units spawned around a point (packed in a square, as SC2 places them).
struct SpawnGroup {
  bool ally = true;
  UnitType type = UnitType::kMarine;
  int count = 1;
  float x = 0, y = 0;
};

enum class EnemyOrder : uint8_t {
  kAttackMove,               // attack-move to (attack_x, attack_y)
  kAttackMoveRandomBetween,  // attack-move to a uniform point on the segment attack -> attack2
  kAttackAllies,             // an attack order on the allied group (each enemy chases an ally)
  kNone,                     // stand and auto-acquire (static defences)
  kSmacV2,                   // every step, each idle enemy attacks the closest ally
};

enum class StartPositions : uint8_t { kSurroundedAndReflect, kSurrounded, kReflect };

struct CombatScenario {
  std::string name;  // SMAC map name, e.g. "5m_vs_6m"
  std::string description;
  int episode_limit = 0;
  Race ally_race = Race::kTerran;
  Race enemy_race = Race::kTerran;
  // Unit-type one-hot position of each type (index = position, empty = no type bits). SMAC v1
  // numbers enemy types with its own table, which for stalkers_and_zealots differs from the
  // allies' (section 4.1), hence two tables.
  std::vector<UnitType> ally_type_order;
  std::vector<UnitType> enemy_type_order;
  // A side left with only medivacs has lost (SMAC's MMM rule; SMACv2 terran).
  bool medivac_rule = false;
  std::vector<SpawnGroup> groups;
  EnemyOrder enemy_order = EnemyOrder::kAttackMove;
  float attack_x = 9, attack_y = 16;
  float attack2_x = 9, attack2_y = 16;
  PathingGrid ground;  // ground units and the move-action mask
  PathingGrid cliff;   // cliff walkers (colossi); air units use the whole map

  // SMACv2-style generated teams (generated == true): race, default sizes and the type weights.
  bool generated = false;
  int n_units = 0;
  int n_enemies = 0;
  std::vector<UnitType> gen_types;
  std::vector<double> gen_weights;
  std::vector<UnitType> gen_exceptions;  // a team made only of these is redrawn

  int unit_type_bits() const { return static_cast<int>(ally_type_order.size()); }
  int NumAllies() const;   // from groups (fixed scenarios) or n_units
  int NumEnemies() const;  // from groups or n_enemies
};

// All registered scenarios: the 23 SMAC v1 maps and the 15 SMACv2-style ones.
const std::vector<CombatScenario>& CombatScenarios();

// The scenario named `name` (without the "combat/" prefix), or NOT_FOUND.
absl::StatusOr<const CombatScenario*> FindCombatScenario(absl::string_view name);

}  // namespace cadp::combat

#endif  // CADP_CORE_ENVS_COMBAT_SCENARIOS_H_
