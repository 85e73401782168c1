// Private to the combat family's files (combat_*.cc): the engine's constants and the small
// geometry helpers they share.
#ifndef CADP_CORE_ENVS_COMBAT_COMBAT_INTERNAL_H_
#define CADP_CORE_ENVS_COMBAT_COMBAT_INTERNAL_H_

#include <cmath>
#include <cstdint>
#include <string>

#include "core/envs/combat/units.h"

namespace cadp::combat {

inline constexpr float kMoveAmount = 2.0f;      // SMAC: a move order targets a point 2 units away
inline constexpr float kMaskMoveCheck = 1.0f;   // SMAC checks the cell move_amount / 2 away
inline constexpr float kLeash = 1.0f;           // enemy AI keeps a target this far beyond scan range
// SC2 weapons keep firing at a target that has been shot while it stays within range plus the
// weapon's range slop (1 in the stock weapon data), so a unit that backs off a step is still hit.
inline constexpr float kRangeSlop = 1.0f;
// The enemy AI answers an attacker (its own, or a friend's within its sight) for this long after
// the hit, while it can see the attacker.
inline constexpr float kAnswerSeconds = 2.0f;
inline constexpr float kArrived = 0.5f;         // attack-move: close enough to the point
inline constexpr float kHealerSearch = 8.0f;    // enemy medivac: looks for damaged friends this far
inline constexpr float kBeamHalfLength = 1.4f;  // colossus beam: 2.8 x 0.3 across the shot line
inline constexpr float kBeamHalfWidth = 0.15f;
inline constexpr uint16_t kUnreached = 0xFFFF;
inline constexpr int kMaxFlowFields = 16;
inline constexpr int kEndOfStepPasses = 8;
inline constexpr int kPathingPoints = 8;  // SMAC's n_obs_pathing

inline float Len(float dx, float dy) { return std::sqrt(dx * dx + dy * dy); }

inline float Dist(float ax, float ay, float bx, float by) { return Len(bx - ax, by - ay); }

inline float EdgeDist(const Unit& a, const Unit& b) {
  return Dist(a.x, a.y, b.x, b.y) - a.stats->radius - b.stats->radius;
}

inline float HitDamage(const UnitStats& attacker, const Unit& target) {
  float d = attacker.damage;
  if (target.stats->attributes & attacker.bonus_attribute) d += attacker.bonus_damage;
  return d;
}

inline std::string TypeName(UnitType t) { return Stats(t).name; }


}  // namespace cadp::combat

#endif  // CADP_CORE_ENVS_COMBAT_COMBAT_INTERNAL_H_
