#include "core/envs/scripted.h"

#include <cmath>
#include <optional>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/envs/combat/combat_env.h"
#include "core/envs/football/football_env.h"
#include "core/envs/football/football_scripts.h"
#include "core/util/status_macros.h"

namespace cadp::combat {
namespace {

// The available move whose direction best points along (dx, dy); kStop if none helps.
int MoveToward(const Environment& env, int agent, float dx, float dy) {
  static constexpr int kMoves[4] = {kMoveNorth, kMoveSouth, kMoveEast, kMoveWest};
  static constexpr float kDir[4][2] = {{0, 1}, {0, -1}, {1, 0}, {-1, 0}};
  const auto& combat = static_cast<const CombatEnv&>(env);
  const Unit& u = combat.units()[agent];
  int best = kStop;
  float best_dot = 1e-6f;
  for (int m = 0; m < 4; ++m) {
    const float x = u.x + kDir[m][0], y = u.y + kDir[m][1];
    if (!combat.scenario().ground.PathableAt(x, y) || x >= kMapSize || y >= kMapSize) continue;
    const float dot = kDir[m][0] * dx + kDir[m][1] * dy;
    if (dot > best_dot) best_dot = dot, best = kMoves[m];
  }
  return best;
}

int FocusFire(const CombatEnv& env, int agent) {
  const Unit& u = env.units()[agent];
  if (!u.alive) return kNoOp;
  const int n_agents = env.n_agents();
  const int n_actions = env.spec().n_actions;
  auto available = [&](int action) {
    // Mirrors the mask (TargetAvailable) without going through the allocation-free public API.
    const int k = action - kFirstTargetAction;
    const int t = u.stats->healer ? k : n_agents + k;
    if (u.stats->healer && (k >= n_agents || k == agent)) return false;
    if (!u.stats->healer && k >= env.n_enemies()) return false;
    const Unit& v = env.units()[t];
    if (!v.alive || (u.stats->healer && v.stats->healer)) return false;
    const float dx = v.x - u.x, dy = v.y - u.y;
    return dx * dx + dy * dy <= u.shoot * u.shoot;
  };
  int best = -1;
  std::tuple<bool, float, int> best_key{true, 1e30f, 0};
  for (int a = kFirstTargetAction; a < n_actions; ++a) {
    if (!available(a)) continue;
    const int k = a - kFirstTargetAction;
    const Unit& v = env.units()[u.stats->healer ? k : n_agents + k];
    if (u.stats->healer && v.health >= v.health_max) continue;
    // Enemies the weapon reaches without walking first, then the lowest health, then the lowest
    // index. The index, shared by every agent, breaks the ties of first contact (all at full
    // health): with the nearest instead, each agent took its own nearest enemy and the team split
    // its fire (3m: 0.39 -> 0.57 wins, docs/environments.md).
    const float d = std::hypot(v.x - u.x, v.y - u.y);
    const float reach = (u.stats->healer ? u.stats->heal_range : u.stats->range) + u.stats->radius +
                        v.stats->radius;
    const float health = u.stats->healer ? v.health / v.health_max : v.health + v.shield;
    const std::tuple<bool, float, int> key{d > reach, health, k};
    if (key < best_key) best_key = key, best = a;
  }
  if (best >= 0) return best;
  // Nothing to shoot (or heal): walk toward the nearest living enemy (medivac: nearest ally).
  float best_d = 1e30f, tx = 0, ty = 0;
  const int first = u.stats->healer ? 0 : n_agents;
  const int last = u.stats->healer ? n_agents : static_cast<int>(env.units().size());
  for (int i = first; i < last; ++i) {
    const Unit& v = env.units()[i];
    if (!v.alive || i == agent || v.stats->healer) continue;
    const float d = std::hypot(v.x - u.x, v.y - u.y);
    if (d < best_d) best_d = d, tx = v.x - u.x, ty = v.y - u.y;
  }
  if (best_d >= 1e30f) return kStop;
  if (u.stats->healer && best_d < 2.0f) return kStop;
  return MoveToward(env, agent, tx, ty);
}

// SMAC's heuristic AI (starcraft2.py, StarCraft2Env.get_agent_action_heuristic), rule for rule:
//   * a medivac keeps its heal target until that ally dies or is back at full health, then takes
//     the closest living damaged ally that is not a medivac (none: it has nothing to do);
//   * every other unit keeps its attack target until that enemy dies, then takes the closest
//     living enemy (a marauder skips enemy medivacs: it cannot hit air);
//   * "closest" is the distance between centres at the start of the step, the first (lowest)
//     index among equals, starting from the playable diagonal (a strict "<", as SMAC's loop);
//   * the order goes out at any range. SMAC issues it as a raw command past the action mask, so
//     SC2 walks the unit to its target. Our Step accepts only masked actions (and the attack
//     action needs the target within shoot range), so while the target is not attackable the
//     unit takes the available move that points most nearly at it: the one deliberate difference
//     (docs/environments.md). With SMAC's heuristic_rest the mask is respected there too, and the
//     move is SMAC's: along the larger of |dx| and |dy| (north/south on a tie); if our mask does
//     not offer that move (a wall one unit away), the unit stops, where SC2 would walk it to the
//     wall and hold.
// SMAC returns no order (action 0) for a medivac with nothing to heal and for a unit with no
// enemy left; no-op is not available to a living agent here, so it stops instead (an idle unit,
// as a unit with no new order whose last order is done).
int SmacHeuristic(const CombatEnv& env, int agent, bool rest, absl::Span<const uint8_t> avail,
                  int& target) {
  const Unit& u = env.units()[agent];
  if (!u.alive) return kNoOp;
  const int n_agents = env.n_agents();
  const bool healer = u.stats->healer;
  // Our index of SMAC's target id: an ally for a medivac, enemy k = units()[n_agents + k] else.
  auto unit_of = [&](int k) -> const Unit& { return env.units()[healer ? k : n_agents + k]; };
  bool keep = target >= 0;
  if (keep) {
    const Unit& v = unit_of(target);
    keep = v.alive && !(healer && v.health >= v.health_max);
  }
  if (!keep) {
    target = -1;
    float best = std::hypot(static_cast<float>(kMapSize), static_cast<float>(kMapSize));
    const int count = healer ? n_agents : env.n_enemies();
    for (int k = 0; k < count; ++k) {
      const Unit& v = unit_of(k);
      if (!v.alive) continue;
      if (healer && (v.stats->healer || v.health >= v.health_max)) continue;
      if (!healer && u.type == UnitType::kMarauder && v.type == UnitType::kMedivac) continue;
      const float d = std::hypot(v.x - u.x, v.y - u.y);
      if (d < best) best = d, target = k;
    }
    if (target < 0) return kStop;
  }
  const int action = kFirstTargetAction + target;
  if (avail[action]) return action;
  const Unit& v = unit_of(target);
  const float dx = v.x - u.x, dy = v.y - u.y;
  if (!rest) return MoveToward(env, agent, dx, dy);
  const int move = std::fabs(dx) > std::fabs(dy) ? (dx > 0 ? kMoveEast : kMoveWest)
                                                 : (dy > 0 ? kMoveNorth : kMoveSouth);
  return avail[move] ? move : kStop;
}

}  // namespace
}  // namespace cadp::combat

namespace cadp {

absl::StatusOr<ScriptedPolicy> ParseScriptedPolicy(absl::string_view name) {
  if (name == "random") return ScriptedPolicy::kRandom;
  if (name == "focus-fire" || name == "focus_fire") return ScriptedPolicy::kFocusFire;
  if (name == "stop") return ScriptedPolicy::kStop;
  if (name == "run-and-shoot" || name == "run_and_shoot") return ScriptedPolicy::kRunAndShoot;
  if (name == "pass-then-shoot" || name == "pass_then_shoot") return ScriptedPolicy::kPassThenShoot;
  if (name == "pass-and-square" || name == "pass_and_square") return ScriptedPolicy::kPassAndSquare;
  if (name == "smac-heuristic" || name == "smac_heuristic") return ScriptedPolicy::kSmacHeuristic;
  if (name == "smac-heuristic-rest" || name == "smac_heuristic_rest") {
    return ScriptedPolicy::kSmacHeuristicRest;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown scripted policy '", name, "'; accepted: ",
                                                 absl::StrJoin(ScriptedPolicyNames(), ", ")));
}

int RandomAvailableAction(absl::Span<const uint8_t> avail_row, Rng& rng) {
  int n = 0;
  for (uint8_t m : avail_row) n += m != 0;
  if (n == 0) return -1;
  int pick = static_cast<int>(rng.UniformInt(n));
  for (size_t a = 0; a < avail_row.size(); ++a) {
    if (avail_row[a] && pick-- == 0) return static_cast<int>(a);
  }
  return -1;
}

std::vector<std::string> ScriptedPolicyNames() {
  return {"random",          "focus-fire",          "stop",
          "smac-heuristic",  "smac-heuristic-rest", "run-and-shoot",
          "pass-then-shoot", "pass-and-square"};
}

absl::Status ScriptedActionsInto(const Environment& env, ScriptedPolicy policy, Rng& rng,
                                 absl::Span<int32_t> actions, ScriptMemory* memory) {
  const EnvironmentSpec& s = env.spec();
  if (env.needs_reset()) {
    return absl::FailedPreconditionError("the environment needs a reset before scripted actions");
  }
  if (static_cast<int>(actions.size()) != s.n_agents) {
    return absl::InvalidArgumentError(
        absl::StrCat("expected room for ", s.n_agents, " actions, got ", actions.size()));
  }
  const auto* combat = dynamic_cast<const combat::CombatEnv*>(&env);
  const auto* football_env = dynamic_cast<const football::FootballEnv*>(&env);
  switch (policy) {
    case ScriptedPolicy::kRunAndShoot:
      if (football_env == nullptr) {
        return absl::InvalidArgumentError("the run-and-shoot script needs a football scenario");
      }
      football::RunAndShootActions(*football_env, actions);
      return absl::OkStatus();
    case ScriptedPolicy::kPassThenShoot:
    case ScriptedPolicy::kPassAndSquare: {
      const char* name =
          policy == ScriptedPolicy::kPassThenShoot ? "pass-then-shoot" : "pass-and-square";
      if (football_env == nullptr) {
        return absl::InvalidArgumentError(
            absl::StrCat("the ", name, " script needs a football scenario"));
      }
      if (football_env->n_agents() != 3) {
        // Its plan (carrier agent 0, receivers 1 and 2) is 3_vs_1_with_keeper's (T5, T6).
        return absl::InvalidArgumentError(
            absl::StrCat("the ", name,
                         " script is 3_vs_1_with_keeper's (three agents, agent 0 starting "
                         "with the ball); this scenario has ",
                         football_env->n_agents(), " agents"));
      }
      if (memory == nullptr) {
        return absl::InvalidArgumentError(
            absl::StrCat("the ", name, " script keeps its plan across steps: pass a ScriptMemory"));
      }
      if (policy == ScriptedPolicy::kPassThenShoot) {
        football::PassThenShootActions(*football_env, memory->football, actions);
      } else {
        football::PassAndSquareActions(*football_env, memory->football, actions);
      }
      return absl::OkStatus();
    }
    case ScriptedPolicy::kRandom: {
      const std::vector<uint8_t> avail = env.AvailActions();
      for (int i = 0; i < s.n_agents; ++i) {
        actions[i] = RandomAvailableAction(
            absl::MakeConstSpan(avail).subspan(static_cast<size_t>(i) * s.n_actions, s.n_actions),
            rng);
      }
      return absl::OkStatus();
    }
    case ScriptedPolicy::kStop:
      if (combat == nullptr) {
        return absl::InvalidArgumentError("the stop script needs a combat scenario");
      }
      for (int i = 0; i < s.n_agents; ++i)
        actions[i] = combat->units()[i].alive ? combat::kStop : combat::kNoOp;
      return absl::OkStatus();
    case ScriptedPolicy::kFocusFire:
      if (combat == nullptr) {
        return absl::InvalidArgumentError("the focus-fire script needs a combat scenario");
      }
      for (int i = 0; i < s.n_agents; ++i) actions[i] = combat::FocusFire(*combat, i);
      return absl::OkStatus();
    case ScriptedPolicy::kSmacHeuristic:
    case ScriptedPolicy::kSmacHeuristicRest: {
      if (combat == nullptr) {
        return absl::InvalidArgumentError("the smac-heuristic script needs a combat scenario");
      }
      if (memory == nullptr) {
        return absl::InvalidArgumentError(
            "the smac-heuristic script keeps each agent's target across steps: pass a "
            "ScriptMemory");
      }
      if (env.episode_step() == 0 || static_cast<int>(memory->targets.size()) != s.n_agents) {
        memory->targets.assign(s.n_agents, -1);
      }
      memory->avail.resize(static_cast<size_t>(s.n_agents) * s.n_actions);
      env.WriteAvailActions(absl::MakeSpan(memory->avail));
      const bool rest = policy == ScriptedPolicy::kSmacHeuristicRest;
      for (int i = 0; i < s.n_agents; ++i) {
        actions[i] =
            combat::SmacHeuristic(*combat, i, rest,
                                  absl::MakeConstSpan(memory->avail)
                                      .subspan(static_cast<size_t>(i) * s.n_actions, s.n_actions),
                                  memory->targets[i]);
      }
      return absl::OkStatus();
    }
  }
  return absl::InternalError("unhandled scripted policy");
}

absl::StatusOr<std::vector<int32_t>> ScriptedActions(const Environment& env,
                                                     absl::string_view policy, Rng& rng,
                                                     ScriptMemory* memory) {
  ASSIGN_OR_RETURN(ScriptedPolicy p, ParseScriptedPolicy(policy));
  std::vector<int32_t> actions(env.spec().n_agents);
  RETURN_IF_ERROR(ScriptedActionsInto(env, p, rng, absl::MakeSpan(actions), memory));
  return actions;
}

absl::StatusOr<ScriptResult> PlayScriptedEpisodes(Environment& env, absl::string_view policy,
                                                  int episodes, uint64_t seed) {
  ASSIGN_OR_RETURN(ScriptedPolicy p, ParseScriptedPolicy(policy));
  if (episodes < 1) {
    return absl::InvalidArgumentError(absl::StrCat("episodes must be >= 1, got ", episodes));
  }
  Rng rng = Rng(seed).Fork(0x5C41);
  std::vector<int32_t> actions(env.spec().n_agents);
  ScriptMemory memory;
  ScriptResult r;
  double total_return = 0, total_length = 0;
  for (int e = 0; e < episodes; ++e) {
    if (e == 0) {
      env.Reset(seed);
    } else {
      env.Reset();
    }
    bool done = false;
    while (!done) {
      RETURN_IF_ERROR(ScriptedActionsInto(env, p, rng, absl::MakeSpan(actions), &memory));
      ASSIGN_OR_RETURN(StepResult step, env.Step(actions));
      total_return += step.reward;
      done = step.terminated || step.truncated;
      if (done) {
        r.wins += step.info.Won(env.spec()) ? 1 : 0;
        total_length += step.info.episode_step;
      }
    }
  }
  r.episodes = episodes;
  r.win_rate = static_cast<double>(r.wins) / episodes;
  r.mean_return = total_return / episodes;
  r.mean_length = total_length / episodes;
  return r;
}

absl::StatusOr<ScriptResult> PlayScriptedEpisodes(absl::string_view scenario,
                                                  const EnvironmentOptions& options,
                                                  absl::string_view policy, int episodes,
                                                  uint64_t seed) {
  ASSIGN_OR_RETURN(std::unique_ptr<Environment> env, MakeEnvironment(scenario, options, seed));
  return PlayScriptedEpisodes(*env, policy, episodes, seed);
}

absl::StatusOr<std::vector<Frame>> RecordScriptedEpisode(Environment& env, absl::string_view policy,
                                                         uint64_t seed) {
  ASSIGN_OR_RETURN(ScriptedPolicy p, ParseScriptedPolicy(policy));
  env.Reset(seed);
  std::vector<Frame> frames;
  std::optional<Frame> first = env.CurrentFrame();
  if (!first.has_value()) {
    return absl::InvalidArgumentError("this environment has no frames (not a combat scenario)");
  }
  frames.push_back(std::move(*first));
  Rng rng = Rng(seed).Fork(0x5C41);
  std::vector<int32_t> actions(env.spec().n_agents);
  ScriptMemory memory;
  bool done = false;
  while (!done) {
    RETURN_IF_ERROR(ScriptedActionsInto(env, p, rng, absl::MakeSpan(actions), &memory));
    ASSIGN_OR_RETURN(StepResult step, env.Step(actions));
    frames.push_back(*env.CurrentFrame());
    done = step.terminated || step.truncated;
  }
  return frames;
}

}  // namespace cadp
