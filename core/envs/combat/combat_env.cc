// The combat environment: construction, the spec, actions, the step and the reward. Declared in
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
  spec_.step_info_keys = {"battle_won", "dead_allies", "dead_enemies"};  // SMAC's info dict
  spec_.win_key = "battle_won";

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
  int dead_allies = 0, dead_enemies = 0;
  for (int i = 0; i < n_units_; ++i) {
    if (units_[i].alive) continue;
    if (i < n_agents_) {
      ++dead_allies;
    } else {
      ++dead_enemies;
    }
  }
  r.info.values = {end == 1 ? 1.0 : 0.0, static_cast<double>(dead_allies),
                   static_cast<double>(dead_enemies)};  // spec_.step_info_keys' order
  return r;
}

}  // namespace cadp::combat
