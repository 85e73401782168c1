// The combat environment: scenario options and registration. Declared in combat_env.h; the shared
// constants and helpers are in combat_internal.h.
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
