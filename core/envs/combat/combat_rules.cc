// The combat environment: combat rules (damage, shots, splash) and the enemy AI. Declared in
// combat_env.h; the shared constants and helpers are in combat_internal.h.
#include "core/envs/combat/combat_env.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/envs/combat/combat_internal.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp::combat {

bool CombatEnv::CanHit(const Unit& attacker, const Unit& target) const {
  return target.stats->air ? attacker.stats->hits_air : attacker.stats->hits_ground;
}

void CombatEnv::Damage(int attacker, Unit& target, float amount, int hits) {
  // Shields absorb first (0 shield armor); the rest, less armor (at least 0.5), comes off HP.
  for (int h = 0; h < hits; ++h) {
    float d = amount;
    if (target.shield > 0) {
      const float absorbed = std::min(target.shield, d);
      target.shield -= absorbed;
      d -= absorbed;
    }
    if (d > 0) target.health -= std::max(d - target.stats->armor, kMinHitDamage);
  }
  target.since_damage = 0;
  target.last_attacker = attacker;
}

void CombatEnv::Fire(int attacker, int target) {
  Unit& a = units_[attacker];
  Unit& t = units_[target];
  const UnitStats& s = *a.stats;
  a.cooldown =
      s.cooldown + static_cast<float>(rng().Uniform(kCooldownJitterMin, kCooldownJitterMax));
  if (s.suicide) {
    // Baneling: explodes, hitting every opposing ground unit its radius touches, and dies.
    for (int i = 0; i < n_units_; ++i) {
      Unit& v = units_[i];
      if (v.ally == a.ally || !alive_at_start_[i] || v.stats->air) continue;
      if (Dist(a.x, a.y, v.x, v.y) <= s.splash_radius + v.stats->radius) {
        Damage(attacker, v, HitDamage(s, v), s.hits);
      }
    }
    a.health = 0;
    return;
  }
  if (s.line_splash) {
    // Colossus: a beam 2.8 long and 0.3 wide across the shot line, centred on the target.
    float dx = t.x - a.x, dy = t.y - a.y;
    const float d = Len(dx, dy);
    const float px = d > 1e-6f ? -dy / d : 0.0f, py = d > 1e-6f ? dx / d : 1.0f;
    for (int i = 0; i < n_units_; ++i) {
      Unit& v = units_[i];
      if (v.ally == a.ally || !alive_at_start_[i] || v.stats->air) continue;
      if (i != target) {
        const float rx = v.x - t.x, ry = v.y - t.y;
        const float along = std::clamp(rx * px + ry * py, -kBeamHalfLength, kBeamHalfLength);
        const float cx = t.x + along * px - v.x, cy = t.y + along * py - v.y;
        if (Len(cx, cy) > kBeamHalfWidth + v.stats->radius) continue;
      }
      Damage(attacker, v, HitDamage(s, v), s.hits);
    }
    return;
  }
  Damage(attacker, t, HitDamage(s, t), s.hits);
}

int CombatEnv::NearestTarget(int index, float max_edge_distance, bool healers_only) const {
  // The opposing unit that `index` can hit within max_edge_distance, edge to edge as SC2 measures
  // every range (acquisition too): units attacking `index` first (SC2 answers its attackers before
  // other targets), then the nearest.
  const Unit& u = units_[index];
  const int first = u.ally ? n_agents_ : 0, last = u.ally ? n_units_ : n_agents_;
  const float own = u.stats->radius;
  int best = -1;
  bool best_attacks = false;
  float best_d = max_edge_distance;
  for (int i = first; i < last; ++i) {
    const Unit& v = units_[i];
    if (!v.alive || !CanHit(u, v) || (healers_only && !v.stats->healer)) continue;
    const bool attacks = v.target == index;
    if (best_attacks && !attacks) continue;
    const float limit = best_attacks == attacks ? best_d : max_edge_distance;
    const float reach = limit + own + v.stats->radius;  // centre distance that would qualify
    const float dx = v.x - u.x, dy = v.y - u.y;
    const float d2 = dx * dx + dy * dy;
    if (d2 > reach * reach) continue;
    const float d = std::sqrt(d2) - own - v.stats->radius;
    if (best < 0 || attacks != best_attacks || d < best_d) {
      best_d = d, best = i, best_attacks = attacks;
    }
  }
  return best;
}

void CombatEnv::SetTarget(Unit& u, int target) {
  if (target != u.target) u.engaged = false;
  u.target = target;
}

int CombatEnv::AttackerToAnswer(int index) const {
  // An attacker the AI unit answers: the one that hit it within kAnswerSeconds, else the nearest
  // one that hit a friend within its sight as recently; only while it can see (and hit) it. SC2
  // units on attack-move or idle join a fight that a nearby friend is in.
  const Unit& u = units_[index];
  const float sight = u.stats->sight;
  auto usable = [&](int a) {
    if (a < 0 || !units_[a].alive || !CanHit(u, units_[a])) return false;
    return Dist(u.x, u.y, units_[a].x, units_[a].y) <= sight;
  };
  if (u.since_damage <= kAnswerSeconds && usable(u.last_attacker)) return u.last_attacker;
  int best = -1;
  float best_d = 1e30f;
  for (int i : recent_victims_) {  // the AI side's units hit within kAnswerSeconds
    const Unit& f = units_[i];
    if (i == index || !f.alive || f.ally != u.ally) continue;
    if (Dist(u.x, u.y, f.x, f.y) > sight || !usable(f.last_attacker)) continue;
    const Unit& a = units_[f.last_attacker];
    const float d = Dist(u.x, u.y, a.x, a.y);
    if (d < best_d) best_d = d, best = f.last_attacker;
  }
  return best;
}

void CombatEnv::HealerAi(int index) {
  Unit& u = units_[index];
  if (u.target >= 0) {
    const Unit& t = units_[u.target];
    if (t.alive && t.health < t.health_max && u.energy > 0) return;
    u.target = -1;
  }
  // Heal the most damaged friend nearby, else follow the army.
  float best = 1.0f;
  float sx = 0, sy = 0;
  int n = 0;
  for (int i = 0; i < n_units_; ++i) {
    const Unit& v = units_[i];
    if (!v.alive || v.ally != u.ally || v.stats->healer) continue;
    sx += v.x;
    sy += v.y;
    ++n;
    const float frac = v.health / v.health_max;
    if (frac < best && u.energy > 0 && EdgeDist(u, v) <= kHealerSearch) best = frac, u.target = i;
  }
  if (u.target < 0 && n > 0) {
    u.has_move = true;
    u.move_x = sx / n;
    u.move_y = sy / n;
  }
}

void CombatEnv::EnemyAi(int index) {
  // SMAC's enemies hold one attack-move order; SC2's unit AI does the rest (SMAClite's model,
  // smac-like-sim.md section 6.2, where docs/environments.md says why we depart from it).
  Unit& u = units_[index];
  if (u.stats->healer) {
    HealerAi(index);
    return;
  }
  if (u.stats->damage <= 0) return;
  if (u.target >= 0 && !units_[u.target].alive) SetTarget(u, -1);
  if (u.forced_target) {
    if (u.target >= 0) return;  // an attack order on a unit: chase it until it dies
    u.forced_target = false;
    if (scenario_.enemy_order == EnemyOrder::kAttackAllies) {
      SetTarget(u, NearestTarget(index, 1e9f));
      u.forced_target = u.target >= 0;
      return;
    }
  }
  const float scan = u.stats->scan_range;
  if (allies_have_healer_ && u.stats->hits_air &&
      (u.target < 0 || !units_[u.target].stats->healer)) {
    // Healers first (SMAClite's observation of SMAC's AI): a medivac within scan range wins.
    const int healer = NearestTarget(index, scan, /*healers_only=*/true);
    if (healer >= 0) {
      SetTarget(u, healer);
      return;
    }
  }
  if (u.target >= 0) {
    const Unit& t = units_[u.target];
    const float d = EdgeDist(u, t);
    if (d <= u.stats->range + (u.engaged ? kRangeSlop : 0.0f)) return;  // in range: keep at it
    // Out of range: chase a target that stays near (scan range plus a leash), or one that is
    // fighting us while it is in sight; SC2 drops a chase when the target leaves its sight, so
    // one unit cannot lead another away for good.
    const bool fighting = t.target >= 0 && units_[t.target].ally != t.ally;
    const bool in_sight = Dist(u.x, u.y, t.x, t.y) <= u.stats->sight;
    if (d <= scan + kLeash || (fighting && in_sight)) {
      // Chasing: switch to a target the weapon reaches now (SC2 re-targets).
      const int near = NearestTarget(index, u.stats->range);
      if (near >= 0) SetTarget(u, near);
      return;
    }
    SetTarget(u, -1);
  }
  int target = NearestTarget(index, scan);
  if (target < 0) target = AttackerToAnswer(index);
  SetTarget(u, target);
}

CombatEnv::Intent CombatEnv::DecideOrder(int index) {
  Unit& u = units_[index];
  const UnitStats& s = *u.stats;
  u.holding = false;
  Intent in;
  if (u.target >= 0) {
    Unit& t = units_[u.target];
    if (!t.alive) {
      SetTarget(u, -1);
    } else if (s.healer) {
      if (t.health >= t.health_max || u.energy <= 0) {
        SetTarget(u, -1);  // nothing to heal: the order is done
        return in;
      }
      if (EdgeDist(u, t) <= s.heal_range) {
        in.kind = Intent::kHeal;
        u.holding = true;
      } else {
        in.kind = Intent::kMove;
        in.goal_x = t.x, in.goal_y = t.y;
      }
      return in;
    } else if (s.damage <= 0 || !CanHit(u, t)) {
      SetTarget(u, -1);  // SC2 refuses the order; the unit stands
      return in;
    } else {
      if (EdgeDist(u, t) <= s.range + (u.engaged ? kRangeSlop : 0.0f)) {
        u.holding = true;
        if (u.cooldown <= 0) in.kind = Intent::kFire;
      } else {
        in.kind = Intent::kMove;
        in.goal_x = t.x, in.goal_y = t.y;
      }
      return in;
    }
  }
  if (u.has_move) {
    const float d = Dist(u.x, u.y, u.move_x, u.move_y);
    if (!u.ally && d < kArrived) return in;  // attack-move: arrived, idle and auto-acquire
    in.kind = Intent::kMove;
    in.goal_x = u.move_x, in.goal_y = u.move_y;
  }
  return in;
}

void CombatEnv::UpdateAlive() {
  for (Unit& u : units_) {
    if (u.alive && u.health <= 0) {
      u.alive = false;
      u.health = 0;
      u.shield = 0;
      u.target = -1;
      u.engaged = false;
      u.holding = false;
      u.has_move = false;
    }
  }
}

void CombatEnv::Tick() {
  if (ticks_ % 2 == 0) {
    for (Unit& u : units_) u.moved = false;  // separation runs every other tick
  }
  for (int i = 0; i < n_units_; ++i) {
    Unit& u = units_[i];
    alive_at_start_[i] = u.alive;
    if (!u.alive) continue;
    const UnitStats& s = *u.stats;
    u.cooldown = std::max(0.0f, u.cooldown - kTickSeconds);
    u.since_damage += kTickSeconds;
    if (u.shield < u.shield_max && u.since_damage >= kShieldRegenDelaySeconds) {
      u.shield = std::min(u.shield_max, u.shield + kShieldRegenRate * kTickSeconds);
    }
    if (s.race == Race::kZerg && u.health < u.health_max) {
      u.health = std::min(u.health_max, u.health + kZergRegenRate * kTickSeconds);
    }
    if (s.energy_max > 0)
      u.energy = std::min(s.energy_max, u.energy + s.energy_regen * kTickSeconds);
  }
  // Both sides act on one game loop, as in SC2: the AI picks its targets and every unit decides
  // from the state at the tick's start; then all shots land, then all units move. (When the
  // agents moved and fired first, a marine stepping out of range was never shot by an enemy that
  // had it in range.)
  recent_victims_.clear();
  for (int i = n_agents_; i < n_units_; ++i) {
    const Unit& u = units_[i];
    if (u.alive && u.since_damage <= kAnswerSeconds && u.last_attacker >= 0) {
      recent_victims_.push_back(i);
    }
  }
  for (int i = n_agents_; i < n_units_; ++i) {
    if (units_[i].alive) EnemyAi(i);
  }
  for (int i = 0; i < n_units_; ++i) {
    intents_[i] = units_[i].alive ? DecideOrder(i) : Intent();
  }
  for (int i = 0; i < n_units_; ++i) {
    Unit& u = units_[i];
    if (intents_[i].kind == Intent::kFire) {
      Fire(i, u.target);
      u.engaged = true;
    } else if (intents_[i].kind == Intent::kHeal) {
      const UnitStats& s = *u.stats;
      Unit& t = units_[u.target];
      const float amount = std::min(
          {s.heal_rate * kTickSeconds, t.health_max - t.health, u.energy * s.hp_per_energy});
      t.health += amount;
      u.energy -= amount / s.hp_per_energy;
    }
  }
  for (int i = 0; i < n_units_; ++i) {
    if (intents_[i].kind != Intent::kMove) continue;
    Unit& u = units_[i];
    const float x = u.x, y = u.y;
    MoveToward(i, intents_[i].goal_x, intents_[i].goal_y, u.stats->speed * kTickSeconds);
    u.moved |= u.x != x || u.y != y;
  }
  UpdateAlive();
  // Separation every other tick (units move at most 0.18 per tick); a step ends with full passes.
  if (ticks_ % 2 == 1) ResolveOverlaps(1);
  ++ticks_;
}

}  // namespace cadp::combat
