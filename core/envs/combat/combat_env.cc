#include "core/envs/combat/combat_env.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp::combat {
namespace {

constexpr float kMoveAmount = 2.0f;      // SMAC: a move order targets a point 2 units away
constexpr float kMaskMoveCheck = 1.0f;   // SMAC checks the cell move_amount / 2 away
constexpr float kLeash = 1.0f;           // enemy AI keeps a target this far beyond scan range
// SC2 weapons keep firing at a target that has been shot while it stays within range plus the
// weapon's range slop (1 in the stock weapon data), so a unit that backs off a step is still hit.
constexpr float kRangeSlop = 1.0f;
// The enemy AI answers an attacker (its own, or a friend's within its sight) for this long after
// the hit, while it can see the attacker.
constexpr float kAnswerSeconds = 2.0f;
constexpr float kArrived = 0.5f;         // attack-move: close enough to the point
constexpr float kHealerSearch = 8.0f;    // enemy medivac: looks for damaged friends this far
constexpr float kBeamHalfLength = 1.4f;  // colossus beam: 2.8 x 0.3 across the shot line
constexpr float kBeamHalfWidth = 0.15f;
constexpr uint16_t kUnreached = 0xFFFF;
constexpr int kMaxFlowFields = 16;
constexpr int kEndOfStepPasses = 8;
constexpr int kPathingPoints = 8;  // SMAC's n_obs_pathing

float Len(float dx, float dy) { return std::sqrt(dx * dx + dy * dy); }

float Dist(float ax, float ay, float bx, float by) { return Len(bx - ax, by - ay); }

float EdgeDist(const Unit& a, const Unit& b) {
  return Dist(a.x, a.y, b.x, b.y) - a.stats->radius - b.stats->radius;
}

float HitDamage(const UnitStats& attacker, const Unit& target) {
  float d = attacker.damage;
  if (target.stats->attributes & attacker.bonus_attribute) d += attacker.bonus_damage;
  return d;
}

std::string TypeName(UnitType t) { return Stats(t).name; }

}  // namespace

// ---------------------------------------------------------------------------------------------
// Construction and spec.

CombatEnv::CombatEnv(const CombatScenario& scenario, const CombatOptions& options, uint64_t seed)
    : Environment(seed, options.continuing_episode), scenario_(scenario), options_(options) {
  n_agents_ = options_.n_units > 0 ? options_.n_units : scenario_.NumAllies();
  n_enemies_ = options_.n_enemies > 0 ? options_.n_enemies : scenario_.NumEnemies();
  n_units_ = n_agents_ + n_enemies_;
  units_.resize(n_units_);
  last_actions_.assign(n_agents_, -1);
  alive_at_start_.assign(n_units_, 1);
  bodies_.resize(n_units_);
  intents_.resize(n_units_);
  recent_victims_.reserve(n_units_);
  std::fill(std::begin(ally_type_index_), std::end(ally_type_index_), int8_t{-1});
  std::fill(std::begin(enemy_type_index_), std::end(enemy_type_index_), int8_t{-1});
  for (size_t i = 0; i < scenario_.ally_type_order.size(); ++i) {
    ally_type_index_[static_cast<int>(scenario_.ally_type_order[i])] = static_cast<int8_t>(i);
  }
  for (size_t i = 0; i < scenario_.enemy_type_order.size(); ++i) {
    enemy_type_index_[static_cast<int>(scenario_.enemy_type_order[i])] = static_cast<int8_t>(i);
  }
  if (!scenario_.ground.convex || !scenario_.cliff.convex) fields_.resize(kMaxFlowFields);
  BuildSpec();
  // SMAC's reward normaliser: 10 per enemy + the win bonus + the enemies' HP and shields, fixed
  // for the environment's life. SMAC takes the first episode's enemies; here a draw from a stream
  // derived from the creation seed stands in for it (the same for fixed maps, the same
  // distribution for generated teams), so an environment recreated with its seed and restored to
  // a checkpointed random state keeps its reward scale.
  const Rng::State saved = random_state();
  set_random_state(Rng(seed).Fork(0x4D41585257ULL).state());
  DoReset();
  max_reward_ = options_.reward_death_value * n_enemies_ + options_.reward_win;
  for (int k = 0; k < n_enemies_; ++k) {
    max_reward_ += units_[n_agents_ + k].health_max + units_[n_agents_ + k].shield_max;
  }
  set_random_state(saved);
}

void CombatEnv::BuildSpec() {
  const bool terran_gen = scenario_.generated && scenario_.ally_race == Race::kTerran;
  spec_.n_agents = n_agents_;
  spec_.n_actions =
      kFirstTargetAction + (terran_gen ? std::max(n_agents_, n_enemies_) : n_enemies_);
  spec_.episode_limit =
      options_.episode_limit > 0 ? options_.episode_limit : scenario_.episode_limit;
  type_bits_ = scenario_.unit_type_bits();
  ally_shield_ = scenario_.ally_race == Race::kProtoss;
  enemy_shield_ = scenario_.enemy_race == Race::kProtoss;
  const int n_actions = spec_.n_actions;
  // SMAC's blocks: health (and shield) of others only with obs_all_health, one's own only with
  // obs_own_health; 8 surrounding pathing values after the move bits with obs_pathing_grid.
  move_feat_ = 4 + (options_.obs_pathing_grid ? kPathingPoints : 0);
  const int other_health = options_.obs_all_health ? 1 : 0;
  enemy_feat_ = 4 + other_health * (1 + enemy_shield_) + type_bits_;
  ally_feat_ = 4 + other_health * (1 + ally_shield_) + type_bits_ +
               (options_.obs_last_action ? n_actions : 0);
  own_feat_ = (options_.obs_own_health ? 1 + ally_shield_ : 0) + (options_.obs_own_pos ? 2 : 0) +
              type_bits_ +
              (options_.obs_timestep_number ? 1 : 0);
  spec_.obs_size = move_feat_ + n_enemies_ * enemy_feat_ + (n_agents_ - 1) * ally_feat_ + own_feat_;
  ally_state_ = 4 + ally_shield_ + type_bits_;
  enemy_state_ = 3 + enemy_shield_ + type_bits_;
  spec_.state_size = options_.obs_instead_of_state
                         ? n_agents_ * spec_.obs_size  // SMAC: the agents' observations, joined
                         : n_agents_ * ally_state_ + n_enemies_ * enemy_state_ +
                               (options_.state_last_action ? n_agents_ * n_actions : 0) +
                               (options_.state_timestep_number ? 1 : 0);
  spec_.unit_dim = ally_state_;

  spec_.action_names = {"no-op", "stop", "move_north", "move_south", "move_east", "move_west"};
  for (int k = kFirstTargetAction; k < n_actions; ++k) {
    spec_.action_names.push_back(absl::StrCat("target_", k - kFirstTargetAction));
  }
  // Names say "attack_enemy_k" unless the action can also be a heal (MMM, terran).
  const bool has_healer =
      scenario_.ally_race == Race::kTerran && (scenario_.medivac_rule || scenario_.generated);
  for (int k = kFirstTargetAction; k < n_actions; ++k) {
    spec_.action_names[k] = has_healer
                                ? absl::StrCat("attack_enemy_or_heal_ally_", k - kFirstTargetAction)
                                : absl::StrCat("attack_enemy_", k - kFirstTargetAction);
  }

  auto type_names = [&](std::vector<std::string>& out, const std::string& prefix,
                        const std::vector<UnitType>& order) {
    for (UnitType t : order) out.push_back(absl::StrCat(prefix, "type_", TypeName(t)));
  };
  std::vector<std::string>& o = spec_.obs_feature_names;
  o = {"move/north", "move/south", "move/east", "move/west"};
  if (options_.obs_pathing_grid) {
    for (const char* f : {"n4", "s4", "e4", "w4", "ne2", "sw2", "se2", "nw2"}) {
      o.push_back(absl::StrCat("pathing/", f));
    }
  }
  for (int k = 0; k < n_enemies_; ++k) {
    const std::string p = absl::StrCat("enemy_", k, "/");
    for (const char* f : {"attackable", "distance", "rel_x", "rel_y"}) o.push_back(p + f);
    if (options_.obs_all_health) {
      o.push_back(p + "health");
      if (enemy_shield_) o.push_back(p + "shield");
    }
    type_names(o, p, scenario_.enemy_type_order);
  }
  for (int j = 0; j < n_agents_ - 1; ++j) {
    const std::string p = absl::StrCat("ally_", j, "/");
    for (const char* f : {"visible", "distance", "rel_x", "rel_y"}) o.push_back(p + f);
    if (options_.obs_all_health) {
      o.push_back(p + "health");
      if (ally_shield_) o.push_back(p + "shield");
    }
    type_names(o, p, scenario_.ally_type_order);
    if (options_.obs_last_action) {
      for (int a = 0; a < n_actions; ++a) {
        o.push_back(absl::StrCat(p, "last_action_", spec_.action_names[a]));
      }
    }
  }
  if (options_.obs_own_health) {
    o.push_back("own/health");
    if (ally_shield_) o.push_back("own/shield");
  }
  if (options_.obs_own_pos) {
    o.push_back("own/x");
    o.push_back("own/y");
  }
  type_names(o, "own/", scenario_.ally_type_order);
  if (options_.obs_timestep_number) o.push_back("own/timestep");

  std::vector<std::string>& s = spec_.state_feature_names;
  s.clear();
  for (int i = 0; i < n_agents_; ++i) {
    const std::string p = absl::StrCat("ally_", i, "/");
    for (const char* f : {"health", "cooldown_or_energy", "x", "y"}) s.push_back(p + f);
    if (ally_shield_) s.push_back(p + "shield");
    type_names(s, p, scenario_.ally_type_order);
  }
  for (int k = 0; k < n_enemies_; ++k) {
    const std::string p = absl::StrCat("enemy_", k, "/");
    for (const char* f : {"health", "x", "y"}) s.push_back(p + f);
    if (enemy_shield_) s.push_back(p + "shield");
    type_names(s, p, scenario_.enemy_type_order);
  }
  if (options_.state_last_action) {
    for (int i = 0; i < n_agents_; ++i) {
      for (int a = 0; a < n_actions; ++a) {
        s.push_back(absl::StrCat("last_action/agent_", i, "/", spec_.action_names[a]));
      }
    }
  }
  if (options_.state_timestep_number) s.push_back("timestep");
  if (options_.obs_instead_of_state) {
    s.clear();
    for (int i = 0; i < n_agents_; ++i) {
      for (const std::string& name : o) s.push_back(absl::StrCat("agent_", i, "/", name));
    }
  }
  CADP_CHECK(static_cast<int>(o.size()) == spec_.obs_size);
  CADP_CHECK(static_cast<int>(s.size()) == spec_.state_size);
}

// ---------------------------------------------------------------------------------------------
// Reset: spawning.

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

// ---------------------------------------------------------------------------------------------
// Movement and pathing.

const PathingGrid* CombatEnv::GridFor(const Unit& u) const {
  if (u.stats->air) return nullptr;
  return u.stats->cliff_walker ? &scenario_.cliff : &scenario_.ground;
}

bool CombatEnv::PathableFor(int index, float x, float y) const {
  if (x < 0 || y < 0 || x >= kMapSize || y >= kMapSize) return false;
  const PathingGrid* g = GridFor(units_[index]);
  return g == nullptr || g->PathableAt(x, y);
}

bool CombatEnv::LineClear(const PathingGrid& g, float x0, float y0, float x1, float y1) const {
  const float d = Dist(x0, y0, x1, y1);
  const int n = static_cast<int>(d / 0.5f) + 1;
  for (int i = 1; i <= n; ++i) {
    const float t = static_cast<float>(i) / n;
    if (!g.PathableAt(x0 + t * (x1 - x0), y0 + t * (y1 - y0))) return false;
  }
  return true;
}

const CombatEnv::FlowField& CombatEnv::Field(int grid, int goal_cell) const {
  ++field_clock_;
  FlowField* slot = &fields_[0];
  for (FlowField& f : fields_) {
    if (f.grid == grid && f.goal == goal_cell) {
      f.last_used = field_clock_;
      return f;
    }
    if (f.last_used < slot->last_used) slot = &f;
  }
  // Breadth-first search from the goal over 8-connected pathable cells (no corner cutting).
  const PathingGrid& g = grid == 0 ? scenario_.ground : scenario_.cliff;
  slot->grid = grid;
  slot->goal = goal_cell;
  slot->last_used = field_clock_;
  std::fill(slot->dist.begin(), slot->dist.end(), kUnreached);
  uint16_t queue[kMapSize * kMapSize];
  int head = 0, tail = 0;
  slot->dist[goal_cell] = 0;
  queue[tail++] = static_cast<uint16_t>(goal_cell);
  while (head < tail) {
    const int c = queue[head++];
    const int cx = c % kMapSize, cy = c / kMapSize;
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0) continue;
        const int nx = cx + dx, ny = cy + dy;
        if (!g.Pathable(nx, ny)) continue;
        if (dx != 0 && dy != 0 && (!g.Pathable(cx + dx, cy) || !g.Pathable(cx, cy + dy))) continue;
        const int n = ny * kMapSize + nx;
        if (slot->dist[n] != kUnreached) continue;
        slot->dist[n] = static_cast<uint16_t>(slot->dist[c] + 1);
        queue[tail++] = static_cast<uint16_t>(n);
      }
    }
  }
  return *slot;
}

void CombatEnv::TryMove(Unit& u, float dx, float dy, const PathingGrid* g) {
  const float hi = kMapSize - 1e-3f;
  const float nx = std::clamp(u.x + dx, 0.0f, hi), ny = std::clamp(u.y + dy, 0.0f, hi);
  if (g == nullptr || g->PathableAt(nx, ny)) {
    u.x = nx;
    u.y = ny;
  } else if (g->PathableAt(nx, u.y)) {  // slide along the wall
    u.x = nx;
  } else if (g->PathableAt(u.x, ny)) {
    u.y = ny;
  }
}

void CombatEnv::MoveToward(int index, float gx, float gy, float max_dist) {
  Unit& u = units_[index];
  if (max_dist <= 0) return;
  float dx = gx - u.x, dy = gy - u.y;
  const float d = Len(dx, dy);
  if (d < 1e-6f) return;
  const float step = std::min(max_dist, d);
  const PathingGrid* g = GridFor(u);
  bool clear = g == nullptr || g->convex;
  if (!clear) {
    // Whether the straight line is walkable, cached per (unit cell, goal cell) and judged between
    // the cells' centres.
    const int from = static_cast<int>(u.y) * kMapSize + static_cast<int>(u.x);
    const int to = std::clamp(static_cast<int>(gy), 0, kMapSize - 1) * kMapSize +
                   std::clamp(static_cast<int>(gx), 0, kMapSize - 1);
    if (from != u.los_from || to != u.los_to) {
      u.los_from = from;
      u.los_to = to;
      u.los_clear = LineClear(*g, from % kMapSize + 0.5f, from / kMapSize + 0.5f,
                              to % kMapSize + 0.5f, to / kMapSize + 0.5f);
    }
    clear = u.los_clear;
  }
  if (!clear) {
    // Walk the breadth-first flow field toward the goal cell: aim at the best neighbour's centre.
    const int goal = std::clamp(static_cast<int>(gy), 0, kMapSize - 1) * kMapSize +
                     std::clamp(static_cast<int>(gx), 0, kMapSize - 1);
    const FlowField& f = Field(g == &scenario_.ground ? 0 : 1, goal);
    const int cx = static_cast<int>(u.x), cy = static_cast<int>(u.y);
    const uint16_t here = f.dist[cy * kMapSize + cx];
    if (here != kUnreached && here > 0) {
      int best = -1;
      uint16_t best_d = here;
      for (int oy = -1; oy <= 1; ++oy) {
        for (int ox = -1; ox <= 1; ++ox) {
          const int nx = cx + ox, ny = cy + oy;
          if ((ox == 0 && oy == 0) || nx < 0 || ny < 0 || nx >= kMapSize || ny >= kMapSize) {
            continue;
          }
          const uint16_t nd = f.dist[ny * kMapSize + nx];
          if (nd < best_d) best_d = nd, best = ny * kMapSize + nx;
        }
      }
      if (best >= 0) {
        dx = best % kMapSize + 0.5f - u.x;
        dy = best / kMapSize + 0.5f - u.y;
        const float n = Len(dx, dy);
        if (n > 1e-6f) {
          TryMove(u, dx / n * step, dy / n * step, g);
          return;
        }
      }
    }
  }
  TryMove(u, dx / d * step, dy / d * step, g);
}

namespace {

// Moves a body by (dx, dy) if it stays on its pathable cells (sliding along walls); false when
// blocked.
bool Nudge(CombatEnv::Body& b, float dx, float dy) {
  auto ok = [&](float x, float y) {
    if (x < 0 || y < 0 || x >= kMapSize || y >= kMapSize) return false;
    return b.grid == nullptr || b.grid->PathableAt(x, y);
  };
  if (ok(b.x + dx, b.y + dy)) {
    b.x += dx;
    b.y += dy;
  } else if (dx != 0 && ok(b.x + dx, b.y)) {
    b.x += dx;
  } else if (dy != 0 && ok(b.x, b.y + dy)) {
    b.y += dy;
  } else {
    return false;
  }
  return true;
}

}  // namespace

void CombatEnv::ResolveOverlaps(int passes) {
  // SC2 separation: overlapping units of one layer (ground, colossi, air) come apart. Friends push
  // friends, half the overlap each, except that a unit standing to attack holds its ground and
  // the other yields; enemies never push each other: they block, so of two enemies the one that
  // walked in since the last pass is moved back. Static structures never move. Sweep and prune
  // along x over a compact copy of the living units.
  int n = 0;
  float max_radius = 0;
  for (int i = 0; i < n_units_; ++i) {
    const Unit& u = units_[i];
    if (!u.alive) continue;
    const UnitStats& st = *u.stats;
    bodies_[n++] = Body{u.x,
                        u.y,
                        st.radius,
                        static_cast<uint8_t>(st.air ? 2 : (st.cliff_walker ? 1 : 0)),
                        st.speed > 0,
                        u.ally,
                        u.holding,
                        u.moved,
                        static_cast<int16_t>(i),
                        GridFor(u)};
    max_radius = std::max(max_radius, st.radius);
  }
  for (int pass = 0; pass < passes; ++pass) {
    for (int a = 1; a < n; ++a) {  // insertion sort by x: nearly sorted between passes
      const Body v = bodies_[a];
      int b = a - 1;
      while (b >= 0 && bodies_[b].x > v.x) {
        bodies_[b + 1] = bodies_[b];
        --b;
      }
      bodies_[b + 1] = v;
    }
    float worst = 0;  // largest overlap this pass, relative to the radii sum
    for (int p = 0; p < n; ++p) {
      Body& a = bodies_[p];
      const float reach = a.r + max_radius;
      for (int q = p + 1; q < n; ++q) {
        Body& b = bodies_[q];
        float dx = b.x - a.x;
        if (dx >= reach) break;
        const float rr = a.r + b.r;
        float dy = b.y - a.y;
        if (std::fabs(dx) >= rr || std::fabs(dy) >= rr || a.layer != b.layer) continue;
        const float d2 = dx * dx + dy * dy;
        if (d2 >= rr * rr * 0.9801f) continue;  // less than 1% overlap: touching is fine
        const float dist = std::sqrt(d2);
        const float overlap = rr - dist;
        float d = dist;
        if (d < 1e-5f) {  // coincident: separate along a direction fixed by the pair
          const int lo = std::min(a.index, b.index), hi = std::max(a.index, b.index);
          const float angle = 2.399963f * static_cast<float>(lo * 31 + hi);
          const float sign = a.index < b.index ? 1.0f : -1.0f;
          dx = sign * std::cos(angle);
          dy = sign * std::sin(angle);
          d = 1;
        }
        // Who yields: among friends the one that is not holding, among enemies the one that moved;
        // both when the rule cannot tell them apart, and both in the second half of a step's
        // passes, where what is left is a jam (a unit held between a holder and an enemy) that
        // SC2's pathing would never have let form.
        const bool friends = a.ally == b.ally;
        bool ya = friends ? !a.holding : a.moved, yb = friends ? !b.holding : b.moved;
        if (ya == yb || (2 * pass >= passes && passes > 1)) ya = yb = true;
        const float wa = a.movable && ya ? 1.0f : 0.0f, wb = b.movable && yb ? 1.0f : 0.0f;
        if (wa + wb == 0) continue;
        const float ux = dx / d, uy = dy / d;
        // Each moves its share, sliding along walls; a share that a wall (or immobility) stops
        // goes to the other unit.
        const float sa = overlap * wa / (wa + wb), sb = overlap * wb / (wa + wb);
        const bool a_moved = a.movable && Nudge(a, -ux * sa, -uy * sa);
        const bool b_moved = b.movable && Nudge(b, ux * sb, uy * sb);
        if (!a_moved && b.movable) Nudge(b, ux * sa, uy * sa);
        if (!b_moved && a.movable) Nudge(a, -ux * sb, -uy * sb);
        worst = std::max(worst, overlap / rr);
      }
    }
    if (worst < 0.04f) break;  // what is left is a fraction of that: units only touch
  }
  for (int p = 0; p < n; ++p) {
    Unit& u = units_[bodies_[p].index];
    u.x = bodies_[p].x;
    u.y = bodies_[p].y;
  }
}

// ---------------------------------------------------------------------------------------------
// Combat.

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

// ---------------------------------------------------------------------------------------------
// Actions, step and reward.

bool CombatEnv::MoveAvailable(const Unit& u, int action) const {
  float x = u.x, y = u.y;
  switch (action) {
    case kMoveNorth:
      y += kMaskMoveCheck;
      break;
    case kMoveSouth:
      y -= kMaskMoveCheck;
      break;
    case kMoveEast:
      x += kMaskMoveCheck;
      break;
    default:
      x -= kMaskMoveCheck;
      break;
  }
  // SMAC checks the ground pathing grid for every unit.
  return scenario_.ground.PathableAt(x, y) && x < kMapSize && y < kMapSize;
}

bool CombatEnv::TargetAvailable(int agent, int k) const {
  const Unit& u = units_[agent];
  int t;
  if (u.stats->healer) {
    if (k >= n_agents_ || k == agent) return false;
    t = k;
    if (units_[t].stats->healer) return false;
  } else {
    if (k >= n_enemies_) return false;
    t = n_agents_ + k;
  }
  const Unit& v = units_[t];
  if (!v.alive) return false;
  const float dx = v.x - u.x, dy = v.y - u.y;
  return dx * dx + dy * dy <= u.shoot * u.shoot;
}

bool CombatEnv::IsActionAvailable(int agent, int action) const {
  const Unit& u = units_[agent];
  if (!u.alive) return action == kNoOp;
  if (action == kNoOp) return false;
  if (action == kStop) return true;
  if (action < kFirstTargetAction) return MoveAvailable(u, action);
  return TargetAvailable(agent, action - kFirstTargetAction);
}

void CombatEnv::ApplyAction(int agent, int action) {
  Unit& u = units_[agent];
  if (!u.alive) return;
  const int previous_target = u.target;
  const bool previous_move = u.has_move;
  u.target = -1;
  u.has_move = false;
  switch (action) {
    case kNoOp:
    case kStop:
      break;
    case kMoveNorth:
    case kMoveSouth:
    case kMoveEast:
    case kMoveWest: {
      u.has_move = true;
      u.move_x = u.x + (action == kMoveEast ? kMoveAmount : action == kMoveWest ? -kMoveAmount : 0);
      u.move_y = u.y + (action == kMoveNorth   ? kMoveAmount
                        : action == kMoveSouth ? -kMoveAmount
                                               : 0);
      break;
    }
    default: {
      const int k = action - kFirstTargetAction;
      u.target = u.stats->healer ? k : n_agents_ + k;
      if (!u.stats->healer && !CanHit(u, units_[u.target])) {
        // SC2 rejects an attack its weapon cannot make (a marauder on the medivac, which SMAC's
        // mask offers on MMM maps): the previous order carries on.
        u.target = previous_target;
        u.has_move = previous_move;
      }
      break;
    }
  }
  // SMAC repeats the attack command every step; SC2 carries on with the same target.
  if (u.target != previous_target) u.engaged = false;
}

int CombatEnv::GameEnd() const {
  int n_ally = 0, n_enemy = 0, ally_medivac = 0, enemy_medivac = 0;
  for (int i = 0; i < n_units_; ++i) {
    const Unit& u = units_[i];
    if (!u.alive) continue;
    const bool medivac = u.stats->healer;
    if (i < n_agents_) {
      ++n_ally;
      ally_medivac += medivac;
    } else {
      ++n_enemy;
      enemy_medivac += medivac;
    }
  }
  // SMAC's order of checks: with the medivac rule (only_medivac_left), a side without a living
  // non-medivac unit has lost, so both sides dead is a defeat on MMM maps and a draw elsewhere.
  const bool rule = scenario_.medivac_rule;
  if ((n_ally == 0 && n_enemy > 0) || (rule && ally_medivac == n_ally)) return -1;
  if ((n_ally > 0 && n_enemy == 0) || (rule && enemy_medivac == n_enemy)) return 1;
  if (n_ally == 0 && n_enemy == 0) return 0;
  return 2;
}

float CombatEnv::ComputeReward(int game_end) {
  // SMAC's reward_battle: damage dealt to enemies (HP + shield) plus death_value per kill; unless
  // reward_only_positive, minus negative_scale times damage and deaths suffered.
  float delta_enemy = 0, delta_deaths = 0, delta_ally = 0;
  const float neg = options_.reward_negative_scale;
  for (int i = 0; i < n_units_; ++i) {
    Unit& u = units_[i];
    if (u.death_counted) continue;
    const float prev = u.prev_health + u.prev_shield;
    if (i < n_agents_) {
      if (!u.alive) {
        u.death_counted = true;
        if (!options_.reward_only_positive) delta_deaths -= options_.reward_death_value * neg;
        delta_ally += prev * neg;
      } else {
        delta_ally += neg * (prev - u.health - u.shield);
      }
    } else {
      if (!u.alive) {
        u.death_counted = true;
        delta_deaths += options_.reward_death_value;
        delta_enemy += prev;
      } else {
        delta_enemy += prev - u.health - u.shield;
      }
    }
  }
  float reward = 0;
  if (!options_.reward_sparse) {
    reward = options_.reward_only_positive ? std::fabs(delta_enemy + delta_deaths)
                                           : delta_enemy + delta_deaths - delta_ally;
  }
  if (game_end == 1) {
    reward = options_.reward_sparse ? 1.0f : reward + options_.reward_win;
  } else if (game_end == -1) {
    reward = options_.reward_sparse ? -1.0f : reward + options_.reward_defeat;
  }
  if (options_.reward_scale) reward /= max_reward_ / options_.reward_scale_rate;
  return reward;
}

StepResult CombatEnv::DoStep(absl::Span<const int32_t> actions) {
  UpdateAlive();  // units edited to zero health (tests) die before anything happens
  for (Unit& u : units_) {
    u.prev_health = u.health;
    u.prev_shield = u.shield;
  }
  for (int i = 0; i < n_agents_; ++i) {
    ApplyAction(i, actions[i]);
    last_actions_[i] = actions[i];
  }
  if (scenario_.enemy_order == EnemyOrder::kSmacV2) {
    // SMACv2's trigger (every 0.5 game-s): each idle enemy attacks the ally closest to it.
    for (int k = n_agents_; k < n_units_; ++k) {
      Unit& e = units_[k];
      if (!e.alive || e.stats->healer) continue;
      if (e.target >= 0 && units_[e.target].alive) continue;
      int best = -1;
      float best_d = 1e30f;
      for (int i = 0; i < n_agents_; ++i) {
        const Unit& a = units_[i];
        if (!a.alive || !CanHit(e, a)) continue;
        const float d = Dist(e.x, e.y, a.x, a.y);
        if (d < best_d) best_d = d, best = i;
      }
      e.target = best;
      e.forced_target = best >= 0;
    }
  }
  for (int t = 0; t < kTicksPerStep; ++t) Tick();
  ResolveOverlaps(kEndOfStepPasses);
  const int end = GameEnd();
  StepResult r;
  r.reward = ComputeReward(end);
  r.terminated = end != 2;
  r.info.battle_won = end == 1;
  for (int i = 0; i < n_units_; ++i) {
    if (units_[i].alive) continue;
    if (i < n_agents_) {
      ++r.info.dead_allies;
    } else {
      ++r.info.dead_enemies;
    }
  }
  return r;
}

// ---------------------------------------------------------------------------------------------
// Observations, state, masks and frames.

void CombatEnv::WriteAvailActions(absl::Span<uint8_t> out) const {
  const int n_actions = spec_.n_actions;
  CADP_CHECK(static_cast<int>(out.size()) == n_agents_ * n_actions);
  for (int i = 0; i < n_agents_; ++i) {
    uint8_t* row = out.data() + i * n_actions;
    const Unit& u = units_[i];
    std::fill(row, row + n_actions, uint8_t{0});
    if (!u.alive) {
      row[kNoOp] = 1;
      continue;
    }
    row[kStop] = 1;
    for (int a = kMoveNorth; a <= kMoveWest; ++a) row[a] = MoveAvailable(u, a);
    for (int a = kFirstTargetAction; a < n_actions; ++a) {
      row[a] = TargetAvailable(i, a - kFirstTargetAction);
    }
  }
}

void CombatEnv::WriteObservations(absl::Span<float> out) const {
  const int obs_size = spec_.obs_size;
  const int n_actions = spec_.n_actions;
  CADP_CHECK(static_cast<int>(out.size()) == n_agents_ * obs_size);
  std::fill(out.begin(), out.end(), 0.0f);
  const int ally_base = move_feat_ + n_enemies_ * enemy_feat_;
  const int own_base = ally_base + (n_agents_ - 1) * ally_feat_;
  for (int i = 0; i < n_agents_; ++i) {
    const Unit& u = units_[i];
    if (!u.alive) continue;
    float* row = out.data() + i * obs_size;
    for (int a = kMoveNorth; a <= kMoveWest; ++a) row[a - kMoveNorth] = MoveAvailable(u, a);
    if (options_.obs_pathing_grid) {
      // SMAC's get_surrounding_pathing: the cells 2 * move_amount (4) away along the axes and
      // move_amount (2) away on the diagonals of the unit's cell; 1 off the map.
      const int cx = static_cast<int>(u.x), cy = static_cast<int>(u.y);
      static constexpr int kOffsets[kPathingPoints][2] = {{0, 4},  {0, -4}, {4, 0},  {-4, 0},
                                                          {2, 2},  {-2, -2}, {2, -2}, {-2, 2}};
      for (int p = 0; p < kPathingPoints; ++p) {
        const int px = cx + kOffsets[p][0], py = cy + kOffsets[p][1];
        const bool inside = px >= 0 && py >= 0 && px < kMapSize && py < kMapSize;
        row[4 + p] = !inside || scenario_.ground.Pathable(px, py) ? 1.0f : 0.0f;
      }
    }
    const float sight = u.sight;
    const float inv_sight = sight > 0 ? 1.0f / sight : 0.0f;
    for (int k = 0; k < n_enemies_; ++k) {
      const Unit& e = units_[n_agents_ + k];
      if (!e.alive) continue;
      const float dx = e.x - u.x, dy = e.y - u.y;
      const float d = std::sqrt(dx * dx + dy * dy);
      if (!(d < sight)) continue;
      float* f = row + move_feat_ + k * enemy_feat_;
      // SMAC copies the mask bit of action 6 + k (for a medivac that is the heal of ally k).
      f[0] = kFirstTargetAction + k < n_actions ? TargetAvailable(i, k) : 0.0f;
      f[1] = d * inv_sight;
      f[2] = dx * inv_sight;
      f[3] = dy * inv_sight;
      int idx = 4;
      if (options_.obs_all_health) {
        f[idx++] = e.health / e.health_max;
        if (enemy_shield_) f[idx++] = e.shield_max > 0 ? e.shield / e.shield_max : 0.0f;
      }
      const int t = enemy_type_index_[static_cast<int>(e.type)];
      if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
    }
    int slot = 0;
    for (int j = 0; j < n_agents_; ++j) {
      if (j == i) continue;
      const Unit& a = units_[j];
      float* f = row + ally_base + slot * ally_feat_;
      ++slot;
      if (!a.alive) continue;
      const float dx = a.x - u.x, dy = a.y - u.y;
      const float d = std::sqrt(dx * dx + dy * dy);
      if (!(d < sight)) continue;
      f[0] = 1.0f;
      f[1] = d * inv_sight;
      f[2] = dx * inv_sight;
      f[3] = dy * inv_sight;
      int idx = 4;
      if (options_.obs_all_health) {
        f[idx++] = a.health / a.health_max;
        if (ally_shield_) f[idx++] = a.shield_max > 0 ? a.shield / a.shield_max : 0.0f;
      }
      const int t = ally_type_index_[static_cast<int>(a.type)];
      if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
      idx += type_bits_;
      if (options_.obs_last_action && last_actions_[j] >= 0) f[idx + last_actions_[j]] = 1.0f;
    }
    float* f = row + own_base;
    int idx = 0;
    if (options_.obs_own_health) {
      f[idx++] = u.health / u.health_max;
      if (ally_shield_) f[idx++] = u.shield_max > 0 ? u.shield / u.shield_max : 0.0f;
    }
    if (options_.obs_own_pos) {
      f[idx++] = u.x / kMapSize;
      f[idx++] = u.y / kMapSize;
    }
    const int t = ally_type_index_[static_cast<int>(u.type)];
    if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
    idx += type_bits_;
    if (options_.obs_timestep_number) {
      f[idx++] = static_cast<float>(episode_step()) / spec_.episode_limit;
    }
  }
}

void CombatEnv::WriteState(absl::Span<float> out) const {
  CADP_CHECK(static_cast<int>(out.size()) == spec_.state_size);
  if (options_.obs_instead_of_state) {
    WriteObservations(out);  // SMAC's obs_instead_of_state: the observations, agent by agent
    return;
  }
  std::fill(out.begin(), out.end(), 0.0f);
  const float half = kMapSize / 2.0f;
  for (int i = 0; i < n_agents_; ++i) {
    const Unit& u = units_[i];
    if (!u.alive) continue;
    float* f = out.data() + i * ally_state_;
    f[0] = u.health / u.health_max;
    // Medivacs report energy over SMAC's constant 200; others the cooldown in game loops over
    // SMAC's per-type constant (which can exceed 1, as in SMAC).
    f[1] = u.stats->healer ? u.energy / u.stats->max_cooldown_loops
                           : u.cooldown * kTicksPerSecond / u.stats->max_cooldown_loops;
    f[2] = (u.x - half) / kMapSize;
    f[3] = (u.y - half) / kMapSize;
    int idx = 4;
    if (ally_shield_) f[idx++] = u.shield_max > 0 ? u.shield / u.shield_max : 0.0f;
    const int t = ally_type_index_[static_cast<int>(u.type)];
    if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
  }
  const int enemy_base = n_agents_ * ally_state_;
  for (int k = 0; k < n_enemies_; ++k) {
    const Unit& e = units_[n_agents_ + k];
    if (!e.alive) continue;
    float* f = out.data() + enemy_base + k * enemy_state_;
    f[0] = e.health / e.health_max;
    f[1] = (e.x - half) / kMapSize;
    f[2] = (e.y - half) / kMapSize;
    int idx = 3;
    if (enemy_shield_) f[idx++] = e.shield_max > 0 ? e.shield / e.shield_max : 0.0f;
    const int t = enemy_type_index_[static_cast<int>(e.type)];
    if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
  }
  int base = enemy_base + n_enemies_ * enemy_state_;
  if (options_.state_last_action) {
    for (int i = 0; i < n_agents_; ++i) {
      if (last_actions_[i] >= 0) out[base + i * spec_.n_actions + last_actions_[i]] = 1.0f;
    }
    base += n_agents_ * spec_.n_actions;
  }
  if (options_.state_timestep_number) {
    out[base] = static_cast<float>(episode_step()) / spec_.episode_limit;
  }
}

std::optional<Frame> CombatEnv::CurrentFrame() const {
  Frame frame;
  frame.episode_step = episode_step();
  frame.map_width = frame.map_height = kMapSize;
  frame.units.reserve(n_units_);
  for (const Unit& u : units_) {
    UnitFrame f;
    f.team = u.ally ? 0 : 1;
    f.unit_type = u.stats->name;
    f.x = u.x;
    f.y = u.y;
    f.health = u.health;
    f.health_max = u.health_max;
    f.shield = u.shield;
    f.shield_max = u.shield_max;
    f.alive = u.alive;
    f.target = u.alive ? u.target : -1;
    frame.units.push_back(std::move(f));
  }
  return frame;
}

// ---------------------------------------------------------------------------------------------
// Options and registration.

std::vector<OptionInfo> CombatOptionInfos(const CombatScenario& s) {
  const bool v2 = s.generated;
  std::vector<OptionInfo> out = {
      {"sight_range", v2 ? "unit" : "9",
       "observation range (centre distance); 0 hides every other unit" +
           std::string(v2 ? "; 'unit' = SMACv2's per-unit ranges" : "")},
      {"shoot_range", v2 ? "unit" : "6",
       "attack/heal mask range (centre distance)" +
           std::string(v2 ? "; 'unit' = SMACv2's per-unit ranges" : "")},
      {"episode_limit", std::to_string(s.episode_limit), "steps before the time limit"},
      {"obs_last_action", "false", "ally last-action one-hots inside the observation"},
      {"obs_own_pos", v2 ? "true" : "false", "own (x, y) / 32 in the observation"},
      {"obs_timestep_number", "false", "episode_step / episode_limit in the observation"},
      {"obs_all_health", "true", "other units' health (and shield) in the observation"},
      {"obs_own_health", "true", "own health (and shield) in the observation"},
      {"obs_pathing_grid", "false", "8 surrounding pathing values after the move bits"},
      {"obs_terrain_height", "false", "not offered (true is refused: no terrain heights)"},
      {"obs_instead_of_state", "false", "the state is the agents' observations, joined"},
      {"state_last_action", "true", "all agents' last actions in the state"},
      {"state_timestep_number", "false", "episode_step / episode_limit in the state"},
      {"reward_sparse", "false", "+1 win, -1 loss, 0 otherwise"},
      {"reward_only_positive", "true", "SMAC's |damage + kills| reward without penalties"},
      {"reward_scale", "true", "divide rewards by max_reward / reward_scale_rate"},
      {"reward_scale_rate", "20", "an optimal episode's scaled return"},
      {"reward_death_value", "10", "reward per enemy killed"},
      {"reward_win", "200", "reward for winning"},
      {"reward_defeat", "0", "reward for losing"},
      {"reward_negative_scale", "0.5", "weight of damage taken (reward_only_positive=false)"},
      {"continuing_episode", "false", "time limit truncates without terminating"},
  };
  if (v2) {
    out.push_back({"n_units", std::to_string(s.n_units), "allied units (agents), 1..64"});
    out.push_back({"n_enemies", std::to_string(s.n_enemies), "enemy units, 1..64"});
    out.push_back({"start_positions", "surrounded_and_reflect",
                   "surrounded_and_reflect, surrounded or reflect"});
  }
  return out;
}

namespace {

absl::Status Bad(absl::string_view name, absl::string_view value, absl::string_view accepted) {
  return absl::InvalidArgumentError(
      absl::StrCat("option ", name, "='", value, "' is not accepted; accepted: ", accepted));
}

absl::StatusOr<bool> Bool(const EnvironmentOptions& o, absl::string_view name, bool fallback) {
  absl::StatusOr<bool> v = o.GetBool(name, fallback);
  if (!v.ok()) return Bad(name, o.GetString(name, ""), "true, false, 1 or 0");
  return *v;
}

absl::StatusOr<float> Number(const EnvironmentOptions& o, absl::string_view name, double fallback,
                             double lo, double hi) {
  absl::StatusOr<double> v = o.GetDouble(name, fallback);
  if (!v.ok() || *v < lo || *v > hi) {
    return Bad(name, o.GetString(name, ""), absl::StrCat("a number in [", lo, ", ", hi, "]"));
  }
  return static_cast<float>(*v);
}

absl::StatusOr<int> Int(const EnvironmentOptions& o, absl::string_view name, int fallback, int lo,
                        int hi) {
  absl::StatusOr<int> v = o.GetInt(name, fallback);
  if (!v.ok() || *v < lo || *v > hi) {
    return Bad(name, o.GetString(name, ""), absl::StrCat("an integer in [", lo, ", ", hi, "]"));
  }
  return *v;
}

absl::StatusOr<std::optional<float>> Range(const EnvironmentOptions& o, absl::string_view name,
                                           bool v2) {
  if (!o.Has(name)) return std::optional<float>();
  if (v2 && o.GetString(name, "") == "unit") return std::optional<float>();
  absl::StatusOr<double> v = o.GetDouble(name, 0);
  if (!v.ok() || *v < 0 || *v > 64) {
    return Bad(name, o.GetString(name, ""),
               v2 ? "a number in [0, 64] or 'unit'" : "a number in [0, 64]");
  }
  return std::optional<float>(static_cast<float>(*v));
}

}  // namespace

absl::StatusOr<CombatOptions> ParseCombatOptions(const CombatScenario& s,
                                                 const EnvironmentOptions& o) {
  CombatOptions c;
  const bool v2 = s.generated;
  ASSIGN_OR_RETURN(c.sight_range, Range(o, "sight_range", v2));
  ASSIGN_OR_RETURN(c.shoot_range, Range(o, "shoot_range", v2));
  ASSIGN_OR_RETURN(c.episode_limit, Int(o, "episode_limit", s.episode_limit, 1, 100000));
  ASSIGN_OR_RETURN(c.obs_last_action, Bool(o, "obs_last_action", false));
  ASSIGN_OR_RETURN(c.obs_own_pos, Bool(o, "obs_own_pos", v2));
  ASSIGN_OR_RETURN(c.obs_timestep_number, Bool(o, "obs_timestep_number", false));
  ASSIGN_OR_RETURN(c.obs_all_health, Bool(o, "obs_all_health", true));
  ASSIGN_OR_RETURN(c.obs_own_health, Bool(o, "obs_own_health", true));
  ASSIGN_OR_RETURN(c.obs_pathing_grid, Bool(o, "obs_pathing_grid", false));
  ASSIGN_OR_RETURN(c.obs_instead_of_state, Bool(o, "obs_instead_of_state", false));
  ASSIGN_OR_RETURN(const bool terrain_height, Bool(o, "obs_terrain_height", false));
  if (terrain_height) {
    // Refused rather than faked: the simulator's maps hold pathable cells, not SC2's heights.
    return absl::InvalidArgumentError(
        "obs_terrain_height=true is not offered: the combat maps have pathing grids but no "
        "terrain heights (docs/environments.md, Options)");
  }
  ASSIGN_OR_RETURN(c.state_last_action, Bool(o, "state_last_action", true));
  ASSIGN_OR_RETURN(c.state_timestep_number, Bool(o, "state_timestep_number", false));
  ASSIGN_OR_RETURN(c.reward_sparse, Bool(o, "reward_sparse", false));
  ASSIGN_OR_RETURN(c.reward_only_positive, Bool(o, "reward_only_positive", true));
  ASSIGN_OR_RETURN(c.reward_scale, Bool(o, "reward_scale", true));
  ASSIGN_OR_RETURN(c.reward_scale_rate, Number(o, "reward_scale_rate", 20, 1e-6, 1e9));
  ASSIGN_OR_RETURN(c.reward_death_value, Number(o, "reward_death_value", 10, 0, 1e9));
  ASSIGN_OR_RETURN(c.reward_win, Number(o, "reward_win", 200, 0, 1e9));
  ASSIGN_OR_RETURN(c.reward_defeat, Number(o, "reward_defeat", 0, -1e9, 1e9));
  ASSIGN_OR_RETURN(c.reward_negative_scale, Number(o, "reward_negative_scale", 0.5, 0, 1e9));
  ASSIGN_OR_RETURN(c.continuing_episode, Bool(o, "continuing_episode", false));
  if (v2) {
    ASSIGN_OR_RETURN(c.n_units, Int(o, "n_units", s.n_units, 1, 64));
    ASSIGN_OR_RETURN(c.n_enemies, Int(o, "n_enemies", s.n_enemies, 1, 64));
    const std::string sp = o.GetString("start_positions", "surrounded_and_reflect");
    if (sp == "surrounded_and_reflect") {
      c.start_positions = StartPositions::kSurroundedAndReflect;
    } else if (sp == "surrounded") {
      c.start_positions = StartPositions::kSurrounded;
    } else if (sp == "reflect") {
      c.start_positions = StartPositions::kReflect;
    } else {
      return Bad("start_positions", sp, "surrounded_and_reflect, surrounded or reflect");
    }
  }
  return c;
}

absl::StatusOr<std::unique_ptr<CombatEnv>> MakeCombatEnv(const CombatScenario& scenario,
                                                         const EnvironmentOptions& options,
                                                         uint64_t seed) {
  ASSIGN_OR_RETURN(CombatOptions parsed, ParseCombatOptions(scenario, options));
  return std::make_unique<CombatEnv>(scenario, parsed, seed);
}

void RegisterCombatScenarios() {
  for (const CombatScenario& s : CombatScenarios()) {
    const CombatScenario* scenario = &s;
    RegisterEnvironment(ScenarioInfo{"combat/" + s.name, s.description, CombatOptionInfos(s)},
                        [scenario](const EnvironmentOptions& options,
                                   uint64_t seed) -> absl::StatusOr<std::unique_ptr<Environment>> {
                          ASSIGN_OR_RETURN(std::unique_ptr<CombatEnv> env,
                                           MakeCombatEnv(*scenario, options, seed));
                          return std::unique_ptr<Environment>(std::move(env));
                        });
  }
}

}  // namespace cadp::combat
