// Scripted football policies (football-sim.md section 17), reached through the shared scripted
// runner (core/envs/scripted.h: "run-and-shoot", "pass-then-shoot", "pass-and-square";
// `cadpctl env-script`):
//
//   run-and-shoot    T3: every agent holds right and sprint; the carrier shoots once within 12 m
//                    of the goal centre.
//   pass-then-shoot  T5 (3 vs 1 only): the carrier waits three steps for the centre-back to
//                    commit, then short-passes to the agent on the side away from him, who has
//                    started his diagonal run; the receiver carries the ball on the diagonal to
//                    goal until 14 m out (at most 6 steps), turns the stick to the far post and
//                    shoots; the third agent runs right.
//   pass-and-square  T6 (3 vs 1 only): the same opening pass; the receiver walks the ball towards
//                    (50, 0) m until the keeper comes within 6 m (or 12 steps), then short-passes
//                    across to the third agent, who has run to (46, +-4) m on the far side and
//                    shoots first time (the press buffered while the ball travels).
//
// The scripts read the true positions (FootballEnv::players()). Thread-safety: no state of their
// own; pass-then-shoot and pass-and-square keep their plan in a caller's FootballScriptMemory
// (reset at step 0).
//
// Example:
//   football::FootballScriptMemory memory;
//   football::PassThenShootActions(env, memory, absl::MakeSpan(actions));
#ifndef CADP_CORE_ENVS_FOOTBALL_FOOTBALL_SCRIPTS_H_
#define CADP_CORE_ENVS_FOOTBALL_FOOTBALL_SCRIPTS_H_

#include <cstdint>

#include "absl/types/span.h"
#include "core/envs/football/football_env.h"

namespace cadp::football {

// What pass-then-shoot and pass-and-square remember within an episode.
struct FootballScriptMemory {
  int receiver = -1;  // the agent the pass went to, -1 before the pass
  int carried = 0;    // steps the receiver has owned the ball
  int shoot_at = -1;  // pass-then-shoot: the carried step at which he turns the stick, then shoots
  int phase = 0;      // pass-and-square: 0 carry, 1 pass pressed, 2 released, 3 shot pressed
};

// One action per agent for the current step of `env` (actions.size() == n_agents).
void RunAndShootActions(const FootballEnv& env, absl::Span<int32_t> actions);
void PassThenShootActions(const FootballEnv& env, FootballScriptMemory& memory,
                          absl::Span<int32_t> actions);
void PassAndSquareActions(const FootballEnv& env, FootballScriptMemory& memory,
                          absl::Span<int32_t> actions);

}  // namespace cadp::football

#endif  // CADP_CORE_ENVS_FOOTBALL_FOOTBALL_SCRIPTS_H_
