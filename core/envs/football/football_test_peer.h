// FootballEnvTestPeer: test-only access to a FootballEnv's state, so that tests can build a
// situation (players and the ball placed by hand, an owner given, the right team idle) and drive
// the rules one 10 ms substep at a time. Not for production code: the environment's own API is
// Environment's.
//
// Example:
//   using Peer = FootballEnvTestPeer;
//   Peer::ball(*env).vx = 20;
//   Peer::SetRightTeamIdle(*env, true);
//   Peer::Substep(*env);
#ifndef CADP_CORE_ENVS_FOOTBALL_FOOTBALL_TEST_PEER_H_
#define CADP_CORE_ENVS_FOOTBALL_FOOTBALL_TEST_PEER_H_

#include "absl/types/span.h"
#include "core/envs/football/football_env.h"

namespace cadp::football {

class FootballEnvTestPeer {
 public:
  static absl::Span<Player> players(FootballEnv& env) { return absl::MakeSpan(env.players_); }
  static Ball& ball(FootballEnv& env) { return env.ball_; }
  // Makes player p the owner; -1 makes the ball loose. Everyone is then perceived where the
  // test has placed him (no lagged view of the old places).
  static void SetOwner(FootballEnv& env, int p) {
    if (p < 0) {
      env.owner_ = -1;
    } else {
      env.TakeOwnership(p);
    }
    env.ResetPerception();
  }
  // Disables the right team's AI and keeper saves (tests of the left side's rules alone).
  static void SetRightTeamIdle(FootballEnv& env, bool idle) { env.right_idle_ = idle; }
  // Advances one substep (10 ms) without new actions (physics tests).
  static void Substep(FootballEnv& env) { env.Substep(0); }
  // Kicks as a released button would: player p (the owner) plays `button` held `steps` steps.
  static void Kick(FootballEnv& env, int p, int button, int steps) { env.Kick(p, button, steps); }
  // Forgets the loose ball's prediction, so that the next step predicts afresh.
  static void InvalidatePrediction(FootballEnv& env) { env.pred_valid_ = false; }
};

}  // namespace cadp::football

#endif  // CADP_CORE_ENVS_FOOTBALL_FOOTBALL_TEST_PEER_H_
