// FootballEnv: a native approximation of two Google Research Football academy scenarios
// ("football/academy_3_vs_1_with_keeper", "football/academy_counterattack_easy"), with the
// observations, state, rewards and episode ends of the CADP/CDS PyMARL wrapper.
//
// The rules follow ../shared/reference/football-sim.md (section numbers below are its sections):
//   * world: GRF's pitch in an env-oriented metre frame, X = 54.4 x_env, Y = 83.6 y_env (y points
//     down, as GRF's env frame), 10 substeps of 10 ms per env step (R0, section 1);
//   * players: point masses tracking a desired velocity with GRF's acceleration and turn caps,
//     soft discs of radius 0.4 m (R2); the 19 actions with sticky directions, sprint and dribble
//     flags and momentary buttons whose power grows with the steps they are held (R5, section 5);
//   * ball: GRF's 10 ms integrator (gravity, quadratic air drag, bounce, grass friction; no spin),
//     goal and out-of-play tests against the lines (R3);
//   * possession: the owner carries the ball pinned in front of him, a loose ball is claimed by the
//     closest player within reach with a trap test, a per-team "magnet" runs the fastest
//     interceptor onto a loose ball (R4); GRF's auto-aimed passes and shots (R6, R7);
//   * right team: a keeper that positions on the bisector, rushes an unmarked carrier and saves by
//     a reach rule (R8), a pressing defender with a tackle hazard (R9), and recoverers for
//     counterattack_easy (R10); the left team's AI players walk to formation slots (R11).
// Episode ends and reward are the wrapper's (R12): +100 on a goal, -1 on any other terminal step
// (out of play, the right team gaining possession, the ball or a controlled player in our half,
// the 150-step limit), 0 otherwise. All 19 actions are always available.
//
// Thread-safety: as Environment (external synchronization required). Step and the Write* methods
// do not allocate.
//
// Example:
//   ASSIGN_OR_RETURN(auto env, MakeEnvironment("football/academy_3_vs_1_with_keeper",
//                                              EnvironmentOptions(), /*seed=*/1));
//   env->Reset();
//   ASSIGN_OR_RETURN(StepResult r, env->Step({12, 0, 0}));  // agent 0 presses shot
#ifndef CADP_CORE_ENVS_FOOTBALL_FOOTBALL_ENV_H_
#define CADP_CORE_ENVS_FOOTBALL_FOOTBALL_ENV_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/envs/environment.h"
#include "core/envs/registry.h"

namespace cadp::football {

// GRF's default action set (football_action_set.py), in its order.
enum Action : int {
  kIdle = 0,
  kLeft = 1,  // the eight directions: left = -x, top = -y (GRF's env frame)
  kTopLeft = 2,
  kTop = 3,
  kTopRight = 4,
  kRight = 5,
  kBottomRight = 6,
  kBottom = 7,
  kBottomLeft = 8,
  kLongPass = 9,
  kHighPass = 10,
  kShortPass = 11,
  kShot = 12,
  kSprint = 13,
  kReleaseDirection = 14,
  kReleaseSprint = 15,
  kSliding = 16,
  kDribble = 17,
  kReleaseDribble = 18,
};
inline constexpr int kNumActions = 19;

// Units and geometry (section 1).
inline constexpr float kXScale = 54.4f;        // metres per env unit along x
inline constexpr float kYScale = 83.6f;        // metres per env unit along y
inline constexpr float kGoalLineX = 55.17f;    // the ball centre crossing here is over the line
inline constexpr float kSideLineY = 36.17f;    // likewise for the side lines
inline constexpr float kGoalHalfWidth = 3.7f;  // posts at |Y| = 3.7
inline constexpr float kGoalHeight = 2.5f;     // crossbar
inline constexpr float kBallRadius = 0.11f;    // z of a resting ball
inline constexpr float kRimX = 60.0f, kRimY = 40.0f;  // where players may stand
inline constexpr float kDt = 0.01f;                   // engine substep (s)
inline constexpr int kSubsteps = 10;                  // substeps per env step (0.1 s)

enum class Role : uint8_t {
  kGoalkeeper,
  kCentreBack,
  kFullBack,  // LB, RB
  kDefensiveMid,
  kCentralMid,
  kWideMid,  // LM, RM
  kAttackingMid,
  kCentreForward,
};

// What drives a player.
enum class Brain : uint8_t {
  kAgent,      // a controlled player (agent i)
  kKeeper,     // R8 (the right keeper) or R11's left keeper
  kPresser,    // R9: the right defenders goal-side of the ball at the start
  kRecoverer,  // R10: the right outfielders behind the ball at the start
  kFormation,  // R11: a left AI outfielder walking to his formation slot
};

struct PlayerStart {
  float x_s, y_s;  // the scenario file's numbers (the right team's in its own mirrored frame)
  Role role;
};

struct FootballScenario {
  std::string name;  // "academy_3_vs_1_with_keeper"
  std::string description;
  std::vector<PlayerStart> left, right;     // scenario order (GRF's left_team / right_team)
  float ball_x_s = 0, ball_y_s = 0;         // env units, placed exactly
  int n_agents = 0;                         // controlled: the last n_agents left players
  std::array<int, 2> observed_right{0, 1};  // the wrapper's right_team[0], right_team[1]
};

// The registered scenarios (static storage).
const std::vector<FootballScenario>& FootballScenarios();

enum class RewardKind : uint8_t {
  kWrapper,      // CADP/CDS: +100 goal, -1 on another terminal step
  kScoring,      // GRF's scoring: +1 goal for, -1 against
  kCheckpoints,  // GRF's scoring,checkpoints: scoring plus 0.1 per distance ring, per agent
};

struct FootballOptions {
  int episode_limit = 150;  // the wrapper's time_limit
  RewardKind reward = RewardKind::kWrapper;
  float reward_win = 100;       // wrapper: a goal
  float reward_defeat = -1;     // wrapper: any other terminal step
  bool end_on_own_half = true;  // the wrapper's "ball or a controlled player at x < 0" rule
  // The wrapper sets info["episode_limit"] at its time limit, so PyMARL bootstraps through a
  // timeout (CADP's gfootball.py step; football-sim.md section 11.2).
  bool continuing_episode = true;
};

std::vector<OptionInfo> FootballOptionInfos();
absl::StatusOr<FootballOptions> ParseFootballOptions(const EnvironmentOptions& options);

// One player as the simulator holds it. Positions and velocities in metres and m/s in the
// env-oriented frame; tests edit them through FootballEnvTestPeer (football_test_peer.h) to
// build situations.
struct Player {
  bool left = true;
  Role role = Role::kCentralMid;
  Brain brain = Brain::kFormation;
  float x = 0, y = 0, vx = 0, vy = 0;
  float fx = 1, fy = 0;          // facing (unit)
  float prev_x = 0, prev_y = 0;  // at the start of the env step (observation directions)
  float start_x = 0, start_y = 0;
  float want_vx = 0, want_vy = 0;  // desired velocity, decided once per env step
  float top_speed = 7.6f;
  float ball_control = 0.5f;  // GRF profile stat times the difficulty factor
  // Agent controls (R5).
  int direction = 0;  // 0 none, else the action 1..8
  bool sprint = false, dribble = false;
  int held_button = -1, held_steps = 0;          // a pass/shot button held down
  int pending_button = -1, pending_steps = 0;    // released: kicks at substep 3 of this step
  int buffered_button = -1, buffered_steps = 0;  // pressed without the ball (one-touch)
  float buffer_left = 0;                         // s the buffered press stays valid
  float lockout = 0;       // s after a kick: direction ignored, speed capped at walk
  float no_claim = 0;      // s during which he cannot claim a loose ball
  float sprint_touch = 0;  // s since the last touch while sprinting with the ball
  float avg_speed = 0;     // recent average speed (R9's v-bar)
};

struct Ball {
  float x = 0, y = 0, z = kBallRadius;
  float vx = 0, vy = 0, vz = 0;
  float prev_x = 0, prev_y = 0, prev_z = kBallRadius;  // at the start of the env step
};

// Counts of rule events in the current episode, for the scripted checks of section 17 (why an
// attack failed: a missed first touch, a tackle, a save) and for docs; not observed by agents.
struct FootballEvents {
  int passes = 0, shots = 0;
  int trap_fails = 0;     // R4: a loose ball within reach that bounced off (0.3 x its speed)
  int tackles = 0;        // R9: the ball knocked loose from the carrier
  int keeper_checks = 0;  // R8: a ball bound for goal reached the keeper's closest approach
  int catches = 0, parries = 0;
  int keeper_hands = 0;  // R8: a loose ball in the box caught within 1.2 m
};

// What the right team perceives: everyone's position and velocity, the ball and its owner, as
// they were R9's reaction delay ago (0.14 s, 14 substeps).
inline constexpr int kReactionSubsteps = 14;
inline constexpr int kMaxPlayers = 22;
struct Perception {
  std::array<float, kMaxPlayers> x{}, y{}, vx{}, vy{};
  float bx = 0, by = 0, bvx = 0, bvy = 0;
  int owner = -1;
};

// Why an episode ended (the step-info flags).
struct EndFlags {
  bool goal = false, conceded = false, out_of_play = false, possession_change = false,
       own_half = false;
  bool any() const { return goal || conceded || out_of_play || possession_change || own_half; }
};

class FootballEnv final : public Environment {
 public:
  FootballEnv(const FootballScenario& scenario, const FootballOptions& options, uint64_t seed);

  const EnvironmentSpec& spec() const override { return spec_; }
  void WriteObservations(absl::Span<float> out) const override;
  void WriteState(absl::Span<float> out) const override;
  void WriteAvailActions(absl::Span<uint8_t> out) const override;
  // Players (team 0 left, 1 right; unit_type the role, "agent_<i>" for controlled ones) and the
  // ball (team 2, unit_type "ball", target = the owner's index in units, -1 loose). x and y are
  // metres from the pitch rim's top-left corner: X + 60, Y + 40 (map 120 x 80).
  std::optional<Frame> CurrentFrame() const override;

  const FootballScenario& scenario() const { return scenario_; }
  int n_agents() const { return scenario_.n_agents; }
  // Left players 0..n_left-1, then right players; left player of agent i: agent_player(i).
  absl::Span<const Player> players() const { return players_; }
  int n_left() const { return n_left_; }
  int agent_player(int agent) const { return n_left_ - scenario_.n_agents + agent; }
  int right_player(int k) const { return n_left_ + k; }
  const Ball& ball() const { return ball_; }
  // The player index owning the ball, -1 when it is loose.
  int owner() const { return owner_; }
  // The last pass's receiver (player index), -1 before any pass this episode.
  int last_pass_receiver() const { return last_pass_receiver_; }
  // Why the current episode ended (all false while it runs).
  const EndFlags& end_flags() const { return end_; }
  // What happened in the current episode so far.
  const FootballEvents& events() const { return events_; }

  // Ball integrator, one 10 ms substep (R3), exposed for tests.
  static void IntegrateBall(Ball& b);

 protected:
  void DoReset() override;
  StepResult DoStep(absl::Span<const int32_t> actions) override;
  bool IsActionAvailable(int, int action) const override {
    return action >= 0 && action < kNumActions;
  }

 private:
  friend class FootballEnvTestPeer;  // football_test_peer.h: tests build situations

  void BuildSpec();
  void ApplyAction(int agent, int action);
  void Decide();  // desired velocities of everyone, once per env step
  void DecideAgent(int p);
  void DecideKeeper(int p);
  void DecidePresser(int p);
  void DecideRecoverer(int p);
  void DecideFormation(int p);
  void PredictBall();
  void ComputeIntercepts();
  void Substep(int k);
  void MovePlayer(Player& pl, bool frozen);
  void Separate();
  void ClaimLooseBall();
  void Tackles();
  void KeeperSave();
  void Kick(int p, int button, int steps);
  void Pass(int p, int button, int steps);
  void Shoot(int p, int steps);
  void TakeOwnership(int p);
  void PinBall();  // places the ball at the owner's feet
  float Pressure(int p) const;
  int Carrier() const;  // the left owner, or -1
  // The right team's lagged view (R9), and its carrier (a left owner, or -1).
  const Perception& Seen() const;
  int SeenCarrier() const;
  void Perceive();         // records this substep's positions in the reaction-delay ring
  void ResetPerception();  // fills the ring with the present (reset, test setups)
  float DesiredSpeed(const Player& pl) const;
  float StepReward(const EndFlags& end, bool at_limit);

  const FootballScenario& scenario_;
  FootballOptions options_;
  EnvironmentSpec spec_;
  int n_left_ = 0, n_players_ = 0;
  std::vector<Player> players_;
  Ball ball_;
  int owner_ = -1;
  int last_owner_team_ = -1;  // 0 left, 1 right, -1 never owned
  int last_toucher_ = -1;
  int last_pass_receiver_ = -1;
  bool right_idle_ = false;
  bool first_step_ = true;
  EndFlags end_;
  FootballEvents events_;
  // The last kReactionSubsteps + 1 substeps' positions (a ring; perception_head_ is the newest).
  std::array<Perception, kReactionSubsteps + 1> perception_{};
  int perception_head_ = 0;
  // A shot or pass bound for the right goal (R8's save logic).
  bool bound_for_goal_ = false;
  bool bound_judged_ = false;                      // R8 has judged this shot (save or beaten)
  float bound_time_ = 0;                           // s since the ball was first seen bound for goal
  float bound_keeper_x_ = 0, bound_keeper_y_ = 0;  // where the keeper stood at that moment
  float bound_reach_scale_ = 1;                    // and the quality of his dive, drawn then
  float shot_age_ = 1e9f;                          // s since the last shot was kicked
  // Ball prediction at 0.1 s intervals (R4's magnet, R8) and each player's intercept.
  static constexpr int kHorizon = 30;
  // A ring: predicted(k) is the ball (k + 1) x 0.1 s ahead of the last Decide.
  std::array<Ball, kHorizon> pred_{};
  int pred_head_ = 0;
  bool pred_valid_ = false;  // false after a reset: the next prediction starts afresh
  const Ball& predicted(int k) const { return pred_[(pred_head_ + k) % kHorizon]; }
  std::vector<float> intercept_t_;
  std::vector<float> intercept_x_, intercept_y_;
  std::array<int, 2> fastest_{-1, -1};  // per team: the fastest interceptor of a loose ball
  // Checkpoint rewards (GRF's CheckpointRewardWrapper): rings collected per agent.
  std::vector<int> checkpoints_;
};

absl::StatusOr<std::unique_ptr<FootballEnv>> MakeFootballEnv(const FootballScenario& scenario,
                                                             const EnvironmentOptions& options,
                                                             uint64_t seed);

// Registers "football/<name>" for every FootballScenarios() entry (called by the registry).
void RegisterFootballScenarios();

}  // namespace cadp::football

namespace cadp {
using football::RegisterFootballScenarios;
}  // namespace cadp

#endif  // CADP_CORE_ENVS_FOOTBALL_FOOTBALL_ENV_H_
