// Unit types of the combat simulator and their StarCraft II statistics at "Normal" game speed.
//
// SMAC runs StarCraft II with 16 game loops per game-second and 8 loops per environment step
// (0.5 game-seconds). Speeds and cooldowns here are Normal-speed values (Liquipedia's "Faster"
// values divided by 1.4 for speed and multiplied by 1.4 for cooldowns), so that one step moves and
// shoots exactly as in SMAC. Sources: docs/environments.md and ../shared/reference/smac-like-sim.md
// section 1.1.
//
// Thread-safety: the tables are immutable; safe for concurrent use.
#ifndef CADP_CORE_ENVS_COMBAT_UNITS_H_
#define CADP_CORE_ENVS_COMBAT_UNITS_H_

#include <cstdint>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace cadp::combat {

enum class UnitType : uint8_t {
  kMarine,
  kMarauder,
  kMedivac,
  kStalker,
  kZealot,
  kColossus,
  kHydralisk,
  kZergling,
  kBaneling,
  kSpineCrawler,
};
inline constexpr int kNumUnitTypes = 10;

enum class Race : uint8_t { kTerran, kProtoss, kZerg };

// Attribute bits (bonus damage applies against targets with the bonus attribute).
enum Attribute : uint32_t {
  kLight = 1u << 0,
  kArmored = 1u << 1,
  kBiological = 1u << 2,
  kMechanical = 1u << 3,
  kMassive = 1u << 4,
  kStructure = 1u << 5,
};

// One unit type. Distances are map units (a pathing cell is 1 x 1); times are game-seconds.
struct UnitStats {
  const char* name;  // "marine", ...
  Race race;
  float health;
  float shield;  // maximum shield (Protoss), 0 otherwise
  float armor;   // subtracted from each hit's HP damage
  uint32_t attributes;
  float radius;
  float sight;  // SC2 sight; SMACv2's per-unit sight range
  float speed;  // map units per game-second
  // Weapon (damage 0 for units without one). Range is edge to edge.
  float damage;
  float bonus_damage;
  uint32_t bonus_attribute;
  int hits;  // hits per attack (zealot, colossus: 2)
  float range;
  float cooldown;            // game-seconds between attacks
  float max_cooldown_loops;  // SMAC's normalising constant for the state's cooldown feature
  bool hits_ground;
  bool hits_air;
  float scan_range;  // enemy AI target acquisition range, edge to edge like every SC2 range
  // Special abilities.
  bool air = false;
  bool cliff_walker = false;  // colossus: crosses cliffs
  bool healer = false;        // medivac: heals allies with energy
  bool suicide = false;       // baneling: explodes on attack
  float splash_radius = 0;    // baneling explosion radius (centre to target edge)
  bool line_splash = false;   // colossus beam
  float heal_rate = 0;        // HP per game-second
  float heal_range = 0;
  float energy_start = 0, energy_max = 0, energy_regen = 0;
  float hp_per_energy = 0;
};

// The statistics of `type`.
const UnitStats& Stats(UnitType type);

// "marine" -> kMarine; INVALID_ARGUMENT for an unknown name.
absl::StatusOr<UnitType> UnitTypeFromName(absl::string_view name);

// SMACv2's shoot range for `type` (its weapon range, at least min_attack_range 2).
float SmacV2ShootRange(UnitType type);

// Game time base (SMAC): 16 loops per game-second, 8 loops per environment step.
inline constexpr int kTicksPerSecond = 16;
inline constexpr int kTicksPerStep = 8;
inline constexpr float kTickSeconds = 1.0f / kTicksPerSecond;

// Protoss shields regenerate at 2 per game-second after 10 game-seconds without damage; zerg
// units regenerate 0.2734 HP per game-second.
inline constexpr float kShieldRegenRate = 2.0f;
inline constexpr float kShieldRegenDelaySeconds = 10.0f;
inline constexpr float kZergRegenRate = 0.2734f;

// SC2's random weapon delay added to each cooldown: uniform in [min, max) seconds.
inline constexpr float kCooldownJitterMin = -0.0625f;
inline constexpr float kCooldownJitterMax = 0.125f;

// SC2's minimum damage of a hit on HP after armor.
inline constexpr float kMinHitDamage = 0.5f;

}  // namespace cadp::combat

#endif  // CADP_CORE_ENVS_COMBAT_UNITS_H_
