// The combat environment: reset (spawning, fixed and generated). Declared in combat_env.h; the
// shared constants and helpers are in combat_internal.h.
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

namespace {

void InitUnit(Unit& u, UnitType type, bool ally) {
  const UnitStats& s = Stats(type);
  u = Unit();
  u.type = type;
  u.stats = &s;
  u.ally = ally;
  u.alive = true;
  u.health = u.health_max = s.health;
  u.shield = u.shield_max = s.shield;
  u.energy = s.energy_start;
}

}  // namespace

void CombatEnv::PlaceGroup(int first, int count, float cx, float cy) {
  if (count <= 0) return;
  const int side = static_cast<int>(std::ceil(std::sqrt(static_cast<float>(count))));
  const int rows = (count + side - 1) / side;
  float radius = 0;
  for (int i = first; i < first + count; ++i) radius = std::max(radius, units_[i].stats->radius);
  const float spacing = 2 * radius + 0.1f;
  for (int n = 0; n < count; ++n) {
    Unit& u = units_[first + n];
    const int row = n / side, col = n % side;
    u.x = cx + (col - (side - 1) * 0.5f) * spacing + static_cast<float>(rng().Uniform(-0.1, 0.1));
    u.y = cy + (row - (rows - 1) * 0.5f) * spacing + static_cast<float>(rng().Uniform(-0.1, 0.1));
    u.x = std::clamp(u.x, 0.5f, kMapSize - 0.5f);
    u.y = std::clamp(u.y, 0.5f, kMapSize - 0.5f);
    if (!PathableFor(first + n, u.x, u.y)) {
      // Snap to the nearest pathable cell centre (SC2 places units on pathable ground).
      const PathingGrid* g = GridFor(u);
      float best = 1e9f, bx = u.x, by = u.y;
      for (int c = 0; c < kMapSize * kMapSize; ++c) {
        if (!g->cells[c]) continue;
        const float px = c % kMapSize + 0.5f, py = c / kMapSize + 0.5f;
        const float d = Dist(u.x, u.y, px, py);
        if (d < best) best = d, bx = px, by = py;
      }
      u.x = bx;
      u.y = by;
    }
  }
}

void CombatEnv::SpawnFixed() {
  int next_ally = 0, next_enemy = n_agents_;
  for (const SpawnGroup& g : scenario_.groups) {
    int& next = g.ally ? next_ally : next_enemy;
    for (int n = 0; n < g.count; ++n) InitUnit(units_[next + n], g.type, g.ally);
    PlaceGroup(next, g.count, g.x, g.y);
    next += g.count;
  }
}

void CombatEnv::SpawnGenerated() {
  const auto& types = scenario_.gen_types;
  const auto& weights = scenario_.gen_weights;
  auto draw = [&]() {
    double u = rng().Uniform(), acc = 0;
    for (size_t t = 0; t < types.size(); ++t) {
      acc += weights[t];
      if (u < acc) return types[t];
    }
    return types.back();
  };
  auto is_exception = [&](UnitType t) {
    return std::find(scenario_.gen_exceptions.begin(), scenario_.gen_exceptions.end(), t) !=
           scenario_.gen_exceptions.end();
  };
  // Allies: i.i.d. weighted draws; a team made only of exception types is redrawn.
  for (;;) {
    bool all_exceptions = true;
    for (int i = 0; i < n_agents_; ++i) {
      InitUnit(units_[i], draw(), true);
      all_exceptions = all_exceptions && is_exception(units_[i].type);
    }
    if (!all_exceptions || scenario_.gen_exceptions.empty()) break;
  }
  for (int i = n_agents_ - 1; i > 0; --i) {  // shuffle
    std::swap(units_[i], units_[rng().UniformInt(i + 1)]);
  }
  // Enemies copy the allied team; extra enemies are drawn the same way.
  for (int k = 0; k < n_enemies_; ++k) {
    InitUnit(units_[n_agents_ + k], k < n_agents_ ? units_[k].type : draw(), false);
  }
  bool surrounded = false;
  switch (options_.start_positions) {
    case StartPositions::kSurroundedAndReflect:
      surrounded = rng().Uniform() > 0.5;
      break;
    case StartPositions::kSurrounded:
      surrounded = true;
      break;
    case StartPositions::kReflect:
      surrounded = false;
      break;
  }
  const float m = kMapSize;
  if (surrounded) {
    PlaceGroup(0, n_agents_, m / 2, m / 2);
    const int n_groups = 1 + static_cast<int>(rng().UniformInt(4));
    int diagonals[4] = {0, 1, 2, 3};
    for (int i = 3; i > 0; --i) std::swap(diagonals[i], diagonals[rng().UniformInt(i + 1)]);
    const float corners[4][2] = {{0, 0}, {0, m}, {m, m}, {m, 0}};
    const float offsets[4][2] = {{14, 14}, {14, 18}, {18, 18}, {18, 14}};
    // Multinomial group sizes (each enemy joins a uniform group); groups take consecutive
    // enemies.
    int sizes[4] = {0, 0, 0, 0};
    for (int k = 0; k < n_enemies_; ++k) ++sizes[rng().UniformInt(n_groups)];
    int first = n_agents_;
    for (int g = 0; g < n_groups; ++g) {
      const int d = diagonals[g];
      const float t = static_cast<float>(rng().Uniform());
      const float px = corners[d][0] * (1 - t) + offsets[d][0] * t;
      const float py = corners[d][1] * (1 - t) + offsets[d][1] * t;
      PlaceGroup(first, sizes[g], px, py);
      first += sizes[g];
    }
  } else {
    for (int i = 0; i < n_agents_; ++i) {
      units_[i].x = static_cast<float>(rng().Uniform(0.5, m / 2 - 1));
      units_[i].y = static_cast<float>(rng().Uniform(0.5, m - 0.5));
    }
    for (int k = 0; k < n_enemies_; ++k) {
      Unit& e = units_[n_agents_ + k];
      if (k < n_agents_) {
        e.x = m - units_[k].x;
        e.y = units_[k].y;
      } else {
        e.x = static_cast<float>(rng().Uniform(m / 2, m - 0.5));
        e.y = static_cast<float>(rng().Uniform(0.5, m - 0.5));
      }
    }
  }
}

void CombatEnv::SortAllies() {
  // SMAC numbers agents by (unit type, x, y).
  std::sort(units_.begin(), units_.begin() + n_agents_, [&](const Unit& a, const Unit& b) {
    const int ta = ally_type_index_[static_cast<int>(a.type)] >= 0
                       ? ally_type_index_[static_cast<int>(a.type)]
                       : static_cast<int>(a.type);
    const int tb = ally_type_index_[static_cast<int>(b.type)] >= 0
                       ? ally_type_index_[static_cast<int>(b.type)]
                       : static_cast<int>(b.type);
    if (ta != tb) return ta < tb;
    if (a.x != b.x) return a.x < b.x;
    return a.y < b.y;
  });
}

void CombatEnv::DoReset() {
  if (scenario_.generated) {
    SpawnGenerated();
  } else {
    SpawnFixed();
  }
  SortAllies();
  allies_have_healer_ = false;
  for (int i = 0; i < n_agents_; ++i) allies_have_healer_ |= units_[i].stats->healer;
  const bool v2 = scenario_.generated;
  for (Unit& u : units_) {
    const UnitStats& s = *u.stats;
    u.sight = options_.sight_range.has_value() ? *options_.sight_range : (v2 ? s.sight : 9.0f);
    u.shoot = options_.shoot_range.has_value() ? *options_.shoot_range
                                               : (v2 ? SmacV2ShootRange(u.type) : 6.0f);
  }
  // The enemy's standing order, issued once at spawn by the map's trigger.
  attack_point_x_ = scenario_.attack_x;
  attack_point_y_ = scenario_.attack_y;
  if (scenario_.enemy_order == EnemyOrder::kAttackMoveRandomBetween) {
    const float t = static_cast<float>(rng().Uniform());
    attack_point_x_ = scenario_.attack_x + t * (scenario_.attack2_x - scenario_.attack_x);
    attack_point_y_ = scenario_.attack_y + t * (scenario_.attack2_y - scenario_.attack_y);
  }
  for (int k = 0; k < n_enemies_; ++k) {
    Unit& e = units_[n_agents_ + k];
    switch (scenario_.enemy_order) {
      case EnemyOrder::kAttackMove:
      case EnemyOrder::kAttackMoveRandomBetween:
        e.has_move = true;
        e.move_x = attack_point_x_;
        e.move_y = attack_point_y_;
        break;
      case EnemyOrder::kAttackAllies:
        e.target = NearestTarget(n_agents_ + k, 1e9f);
        e.forced_target = e.target >= 0;
        break;
      case EnemyOrder::kNone:
      case EnemyOrder::kSmacV2:
        break;
    }
  }
  ResolveOverlaps(8);
  for (Unit& u : units_) {
    u.prev_health = u.health;
    u.prev_shield = u.shield;
    u.death_counted = false;
  }
  std::fill(last_actions_.begin(), last_actions_.end(), -1);
  ticks_ = 0;
}

}  // namespace cadp::combat
