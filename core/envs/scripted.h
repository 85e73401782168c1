// Scripted policies: baselines and sanity checks of whole episodes, for every environment family
// (random) and per family (combat's and football's own scripts). The runner sits above the
// families, as the registry does, so that no family depends on another.
//
//   random      a uniformly random available action per agent (any Environment)
//   focus-fire  every agent attacks the lowest-health (HP + shield) enemy it can shoot - first
//               among those its weapon reaches without walking, then among the attackable ones
//               (the mask), the lowest enemy index among equals, so that the whole team picks
//               the same one - else moves toward the nearest living enemy;
//               medivacs heal the most damaged ally likewise, else follow the nearest ally
//               (combat scenarios only)
//   stop        every living agent stops (allied units never auto-attack, so this loses)
//   smac-heuristic
//               SMAC's heuristic AI (starcraft2.py get_agent_action_heuristic): each agent
//               attacks the enemy closest to it and keeps that target until it dies, walking to
//               it while it is out of shoot range; medivacs heal the closest damaged ally until
//               it is healed or dead (combat scenarios only)
//   smac-heuristic-rest
//               the same with SMAC's heuristic_rest: out of range, the move along the larger of
//               the target's x and y offsets, as SMAC's, and stop when the mask has no such move
//   run-and-shoot, pass-then-shoot, pass-and-square
//               football scenarios only: core/envs/football/football_scripts.h
//
// The scripts read the true unit positions (CombatEnv::units()), as SMAC's scripted baselines do.
// Thread-safety: the functions hold no state of their own; smac-heuristic keeps its targets in a
// caller's ScriptMemory. Each call needs its own Environment, Rng and ScriptMemory.
//
// Example:
//   ASSIGN_OR_RETURN(auto env, MakeEnvironment("combat/3m", {}, /*seed=*/1));
//   ASSIGN_OR_RETURN(ScriptResult r, PlayScriptedEpisodes(*env, "focus-fire", 100, /*seed=*/1));
//   // r.win_rate, r.mean_return, r.mean_length
#ifndef CADP_CORE_ENVS_SCRIPTED_H_
#define CADP_CORE_ENVS_SCRIPTED_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "core/envs/environment.h"
#include "core/envs/football/football_scripts.h"
#include "core/envs/registry.h"
#include "core/util/rng.h"

namespace cadp {

enum class ScriptedPolicy {
  kRandom,
  kFocusFire,
  kStop,
  kSmacHeuristic,
  kSmacHeuristicRest,
  kRunAndShoot,
  kPassThenShoot,
  kPassAndSquare,
};

// "random", "focus-fire", "stop", "smac-heuristic", "smac-heuristic-rest", "run-and-shoot" and
// "pass-then-shoot", "pass-and-square" (or with '_' for '-'); INVALID_ARGUMENT naming them
// otherwise.
absl::StatusOr<ScriptedPolicy> ParseScriptedPolicy(absl::string_view name);

// What a scripted policy remembers between the steps of one episode: smac-heuristic's target per
// agent (SMAC's heuristic_targets, which its reset() clears). ScriptedActionsInto forgets it at
// the first step of an episode (episode_step() == 0), so one memory serves one environment for
// any number of episodes. Allocates on first use only.
//   ScriptMemory memory;
//   RETURN_IF_ERROR(ScriptedActionsInto(env, ScriptedPolicy::kSmacHeuristic, rng, actions,
//                                       &memory));
struct ScriptMemory {
  std::vector<int> targets;                 // per agent: enemy k (a medivac: ally k), -1 for none
  std::vector<uint8_t> avail;               // scratch: the step's action mask
  football::FootballScriptMemory football;  // pass-then-shoot's and pass-and-square's plan
};

// A uniformly random available action from one agent's mask row (n_actions entries, 1 =
// available), or -1 when none is; draws one number from `rng` and does not allocate.
//   int a = RandomAvailableAction(absl::MakeConstSpan(avail).subspan(i * n_actions, n_actions),
//   rng);
int RandomAvailableAction(absl::Span<const uint8_t> avail_row, Rng& rng);

// The accepted policy names, for help texts.
std::vector<std::string> ScriptedPolicyNames();

// Writes one action per agent for the current step of `env` into `actions` (size n_agents; no
// allocation for kStop and kFocusFire, nor for the heuristics after the memory's first use).
// INVALID_ARGUMENT if focus-fire, stop or a heuristic is asked of an environment that is not a
// combat scenario, a football script of one that is not a football scenario, or a heuristic or
// pass-then-shoot without a memory; FAILED_PRECONDITION if the episode needs a
// reset.
absl::Status ScriptedActionsInto(const Environment& env, ScriptedPolicy policy, Rng& rng,
                                 absl::Span<int32_t> actions, ScriptMemory* memory = nullptr);

// The same, returning a new vector.
absl::StatusOr<std::vector<int32_t>> ScriptedActions(const Environment& env,
                                                     absl::string_view policy, Rng& rng,
                                                     ScriptMemory* memory = nullptr);

struct ScriptResult {
  int episodes = 0;
  int wins = 0;
  double win_rate = 0;     // battles won / episodes
  double mean_return = 0;  // undiscounted episode return
  double mean_length = 0;  // steps
};

// Plays `episodes` episodes of `policy` on `env`: the first reset uses `seed` (Reset(seed)), later
// ones continue the stream; the policy's own randomness comes from a stream derived from `seed`.
absl::StatusOr<ScriptResult> PlayScriptedEpisodes(Environment& env, absl::string_view policy,
                                                  int episodes, uint64_t seed);

// Creates scenario `scenario` (e.g. "combat/3m") with `options` and plays as above.
absl::StatusOr<ScriptResult> PlayScriptedEpisodes(absl::string_view scenario,
                                                  const EnvironmentOptions& options,
                                                  absl::string_view policy, int episodes,
                                                  uint64_t seed);

// Plays one episode of `policy` on `env` from Reset(seed) and returns its frames: the frame after
// the reset, then one after every step (CurrentFrame()). INVALID_ARGUMENT for an environment
// without frames or an unknown policy.
//   ASSIGN_OR_RETURN(std::vector<Frame> frames, RecordScriptedEpisode(*env, "focus-fire", 7));
absl::StatusOr<std::vector<Frame>> RecordScriptedEpisode(Environment& env, absl::string_view policy,
                                                         uint64_t seed);

}  // namespace cadp

#endif  // CADP_CORE_ENVS_SCRIPTED_H_
