// The football environment: scenarios, options, the spec, observations and state, the step's
// episode ends and reward, frames and registration. The rules of play are in
// football_actions.cc (actions, kicks), football_ai.cc (decisions) and football_physics.cc
// (substeps: movement, the ball, possession, tackles, saves).
#include "core/envs/football/football_env.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp::football {

// ---------------------------------------------------------------------------------------------
// Scenarios (section 10: gfootball/scenarios/academy_*.py, restated).

const std::vector<FootballScenario>& FootballScenarios() {
  static const std::vector<FootballScenario>* scenarios = [] {
    auto* out = new std::vector<FootballScenario>();
    FootballScenario a;
    a.name = "academy_3_vs_1_with_keeper";
    a.description =
        "GRF academy: 3 attackers and our keeper vs a keeper and a pressing centre-back "
        "(CADP/CDS wrapper layouts)";
    a.left = {{-1.0f, 0.0f, Role::kGoalkeeper},
              {0.6f, 0.0f, Role::kCentralMid},
              {0.7f, 0.2f, Role::kCentralMid},
              {0.7f, -0.2f, Role::kCentralMid}};
    a.right = {{-1.0f, 0.0f, Role::kGoalkeeper}, {-0.75f, 0.0f, Role::kCentreBack}};
    a.ball_x_s = 0.62f;
    a.ball_y_s = 0.0f;
    a.n_agents = 3;
    out->push_back(std::move(a));

    FootballScenario c;
    c.name = "academy_counterattack_easy";
    c.description =
        "GRF academy: a 4-man counterattack from the halfway line against one defender in front "
        "and nine recovering (CADP/CDS wrapper layouts)";
    c.left = {{-1.0f, 0.0f, Role::kGoalkeeper},        {-0.672f, -0.19576f, Role::kFullBack},
              {-0.75f, -0.06356f, Role::kCentreBack},  {-0.75f, 0.063559f, Role::kCentreBack},
              {-0.672f, 0.19576f, Role::kFullBack},    {-0.434f, -0.10568f, Role::kCentralMid},
              {-0.434f, 0.10568f, Role::kCentralMid},  {0.5f, -0.3161f, Role::kCentralMid},
              {0.25f, -0.1f, Role::kWideMid},          {0.25f, 0.1f, Role::kWideMid},
              {0.35f, 0.316102f, Role::kCentreForward}};
    c.right = {{-1.0f, 0.0f, Role::kGoalkeeper},        {0.128f, -0.19576f, Role::kFullBack},
               {0.4f, -0.06356f, Role::kCentreBack},    {-0.4f, 0.063559f, Role::kCentreBack},
               {0.128f, -0.19576f, Role::kFullBack},    {0.365f, -0.10568f, Role::kCentralMid},
               {0.282f, 0.0f, Role::kCentralMid},       {0.365f, 0.10568f, Role::kCentralMid},
               {0.54f, -0.3161f, Role::kWideMid},       {0.51f, 0.0f, Role::kWideMid},
               {0.54f, 0.316102f, Role::kCentreForward}};
    c.ball_x_s = 0.26f;
    c.ball_y_s = -0.11f;
    c.n_agents = 4;
    out->push_back(std::move(c));
    return out;
  }();
  return *scenarios;
}

// ---------------------------------------------------------------------------------------------
// Options.

std::vector<OptionInfo> FootballOptionInfos() {
  return {
      {"episode_limit", "150", "steps before the time limit (the wrapper's time_limit)"},
      {"reward", "wrapper",
       "wrapper (+reward_win on a goal, reward_defeat on another terminal step), scoring (GRF: "
       "+1 goal, -1 conceded) or checkpoints (GRF's scoring,checkpoints, averaged over agents)"},
      {"reward_win", "100", "wrapper reward for a goal"},
      {"reward_defeat", "-1", "wrapper reward on a terminal step without a goal"},
      {"end_on_own_half", "true",
       "end the episode when the ball or a controlled player reaches x < 0 (the wrapper's rule)"},
      {"continuing_episode", "true",
       "the time limit truncates without terminating (the wrapper's info['episode_limit'], so a "
       "learner bootstraps through it)"},
  };
}

absl::StatusOr<FootballOptions> ParseFootballOptions(const EnvironmentOptions& options) {
  FootballOptions o;
  ASSIGN_OR_RETURN(o.episode_limit, options.GetInt("episode_limit", o.episode_limit));
  if (o.episode_limit < 1) {
    return absl::InvalidArgumentError("option episode_limit must be at least 1");
  }
  const std::string reward = absl::AsciiStrToLower(options.GetString("reward", "wrapper"));
  if (reward == "wrapper") {
    o.reward = RewardKind::kWrapper;
  } else if (reward == "scoring") {
    o.reward = RewardKind::kScoring;
  } else if (reward == "checkpoints" || reward == "scoring,checkpoints") {
    o.reward = RewardKind::kCheckpoints;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("option reward='", reward, "' is not one of wrapper, scoring, checkpoints"));
  }
  ASSIGN_OR_RETURN(double win, options.GetDouble("reward_win", o.reward_win));
  ASSIGN_OR_RETURN(double defeat, options.GetDouble("reward_defeat", o.reward_defeat));
  o.reward_win = static_cast<float>(win);
  o.reward_defeat = static_cast<float>(defeat);
  ASSIGN_OR_RETURN(o.end_on_own_half, options.GetBool("end_on_own_half", o.end_on_own_half));
  ASSIGN_OR_RETURN(o.continuing_episode,
                   options.GetBool("continuing_episode", o.continuing_episode));
  return o;
}

// ---------------------------------------------------------------------------------------------
// Construction and spec.

namespace {

// Section 1: scenario positions are scaled by 55/54.4 in x and 2.36*36/83.6 in y before the
// env-unit conversion; in metres that is 55 x_s and 84.96 y_s.
constexpr float kStartX = 55.0f;
constexpr float kStartY = 84.96f;

const char* RoleName(Role r) {
  switch (r) {
    case Role::kGoalkeeper:
      return "goalkeeper";
    case Role::kCentreBack:
      return "centre_back";
    case Role::kFullBack:
      return "full_back";
    case Role::kDefensiveMid:
      return "defensive_mid";
    case Role::kCentralMid:
      return "central_mid";
    case Role::kWideMid:
      return "wide_mid";
    case Role::kAttackingMid:
      return "attacking_mid";
    case Role::kCentreForward:
      return "centre_forward";
  }
  return "player";
}

}  // namespace

FootballEnv::FootballEnv(const FootballScenario& scenario, const FootballOptions& options,
                         uint64_t seed)
    : Environment(seed, options.continuing_episode), scenario_(scenario), options_(options) {
  n_left_ = static_cast<int>(scenario_.left.size());
  n_players_ = n_left_ + static_cast<int>(scenario_.right.size());
  CADP_CHECK(n_players_ <= kMaxPlayers);
  players_.resize(n_players_);
  intercept_t_.resize(n_players_);
  intercept_x_.resize(n_players_);
  intercept_y_.resize(n_players_);
  checkpoints_.assign(scenario_.n_agents, 0);
  BuildSpec();
  DoReset();
}

void FootballEnv::BuildSpec() {
  const int n = scenario_.n_agents;
  spec_.n_agents = n;
  spec_.n_actions = kNumActions;
  spec_.episode_limit = options_.episode_limit;
  // Obs and state: 2n positions, 2n directions, 2 right players' positions and directions, the
  // ball's position and direction (section 12).
  spec_.obs_size = 4 * n + 8 + 6;
  spec_.state_size = spec_.obs_size;
  spec_.unit_dim = 2;  // the state opens with the controlled players' (x, y)
  spec_.action_names = {"idle",        "left",      "top_left",          "top",
                        "top_right",   "right",     "bottom_right",      "bottom",
                        "bottom_left", "long_pass", "high_pass",         "short_pass",
                        "shot",        "sprint",    "release_direction", "release_sprint",
                        "sliding",     "dribble",   "release_dribble"};
  spec_.step_info_keys = {"goal", "conceded", "out_of_play", "possession_change", "own_half"};
  spec_.win_key = "goal";

  auto& o = spec_.obs_feature_names;
  o = {"ego/x", "ego/y"};
  for (int j = 0; j < n - 1; ++j) {
    o.push_back(absl::StrCat("ally_", j, "/rel_x"));
    o.push_back(absl::StrCat("ally_", j, "/rel_y"));
  }
  o.push_back("ego/dir_x");
  o.push_back("ego/dir_y");
  for (int j = 0; j < n - 1; ++j) {
    o.push_back(absl::StrCat("ally_", j, "/dir_x"));
    o.push_back(absl::StrCat("ally_", j, "/dir_y"));
  }
  for (int k : scenario_.observed_right) {
    o.push_back(absl::StrCat("right_", k, "/rel_x"));
    o.push_back(absl::StrCat("right_", k, "/rel_y"));
  }
  for (int k : scenario_.observed_right) {
    o.push_back(absl::StrCat("right_", k, "/dir_x"));
    o.push_back(absl::StrCat("right_", k, "/dir_y"));
  }
  for (const char* f :
       {"ball/rel_x", "ball/rel_y", "ball/z", "ball/dir_x", "ball/dir_y", "ball/dir_z"}) {
    o.push_back(f);
  }
  auto& s = spec_.state_feature_names;
  s.clear();
  for (int i = 0; i < n; ++i) {
    s.push_back(absl::StrCat("agent_", i, "/x"));
    s.push_back(absl::StrCat("agent_", i, "/y"));
  }
  for (int i = 0; i < n; ++i) {
    s.push_back(absl::StrCat("agent_", i, "/dir_x"));
    s.push_back(absl::StrCat("agent_", i, "/dir_y"));
  }
  for (int k : scenario_.observed_right) {
    s.push_back(absl::StrCat("right_", k, "/x"));
    s.push_back(absl::StrCat("right_", k, "/y"));
  }
  for (int k : scenario_.observed_right) {
    s.push_back(absl::StrCat("right_", k, "/dir_x"));
    s.push_back(absl::StrCat("right_", k, "/dir_y"));
  }
  for (const char* f : {"ball/x", "ball/y", "ball/z", "ball/dir_x", "ball/dir_y", "ball/dir_z"}) {
    s.push_back(f);
  }
  CADP_CHECK(static_cast<int>(o.size()) == spec_.obs_size);
  CADP_CHECK(static_cast<int>(s.size()) == spec_.state_size);
}

void FootballEnv::DoReset() {
  const int first_agent = n_left_ - scenario_.n_agents;
  const float ball_x = scenario_.ball_x_s * kXScale;
  for (int p = 0; p < n_players_; ++p) {
    Player& pl = players_[p];
    pl = Player();
    pl.left = p < n_left_;
    const PlayerStart& st = pl.left ? scenario_.left[p] : scenario_.right[p - n_left_];
    const float sign = pl.left ? 1.0f : -1.0f;  // the right team's entries are mirrored
    pl.role = st.role;
    pl.x = pl.prev_x = pl.start_x = sign * kStartX * st.x_s;
    pl.y = pl.prev_y = pl.start_y = sign * kStartY * st.y_s;
    pl.fx = sign;
    pl.fy = 0;
    // Section 2.3: the right team's stats are scaled by 0.72 (difficulty 0.6); top speed is not.
    pl.ball_control = pl.left ? 0.5f : 0.36f;
    if (pl.left) {
      pl.brain = p >= first_agent               ? Brain::kAgent
                 : st.role == Role::kGoalkeeper ? Brain::kKeeper
                                                : Brain::kFormation;
    } else {
      pl.brain = st.role == Role::kGoalkeeper ? Brain::kKeeper
                 : pl.x > ball_x              ? Brain::kPresser
                                              : Brain::kRecoverer;
    }
  }
  ball_ = Ball();
  ball_.x = ball_.prev_x = ball_x;
  ball_.y = ball_.prev_y = scenario_.ball_y_s * kYScale;
  owner_ = -1;
  last_owner_team_ = -1;
  last_toucher_ = -1;
  last_pass_receiver_ = -1;
  first_step_ = true;
  end_ = EndFlags();
  bound_for_goal_ = false;
  bound_time_ = 0;
  shot_age_ = 1e9f;
  std::fill(checkpoints_.begin(), checkpoints_.end(), 0);
  events_ = FootballEvents();
  pred_valid_ = false;
  ResetPerception();
}

void FootballEnv::ResetPerception() {
  Perceive();
  std::fill(perception_.begin(), perception_.end(), perception_[perception_head_]);
}

// ---------------------------------------------------------------------------------------------
// Observations and state (section 12; raw env units, no normalisation).

void FootballEnv::WriteObservations(absl::Span<float> out) const {
  CADP_CHECK(static_cast<int>(out.size()) == spec_.n_agents * spec_.obs_size);
  const int n = scenario_.n_agents;
  for (int i = 0; i < n; ++i) {
    float* o = out.data() + i * spec_.obs_size;
    const Player& ego = players_[agent_player(i)];
    const float ex = ego.x / kXScale, ey = ego.y / kYScale;
    *o++ = ex;
    *o++ = ey;
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      const Player& q = players_[agent_player(j)];
      *o++ = q.x / kXScale - ex;
      *o++ = q.y / kYScale - ey;
    }
    *o++ = (ego.x - ego.prev_x) / kXScale;
    *o++ = (ego.y - ego.prev_y) / kYScale;
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      const Player& q = players_[agent_player(j)];
      *o++ = (q.x - q.prev_x) / kXScale;
      *o++ = (q.y - q.prev_y) / kYScale;
    }
    for (int k : scenario_.observed_right) {
      const Player& q = players_[right_player(k)];
      *o++ = q.x / kXScale - ex;
      *o++ = q.y / kYScale - ey;
    }
    for (int k : scenario_.observed_right) {
      const Player& q = players_[right_player(k)];
      *o++ = (q.x - q.prev_x) / kXScale;
      *o++ = (q.y - q.prev_y) / kYScale;
    }
    *o++ = ball_.x / kXScale - ex;
    *o++ = ball_.y / kYScale - ey;
    *o++ = ball_.z;
    *o++ = (ball_.x - ball_.prev_x) / kXScale;
    *o++ = (ball_.y - ball_.prev_y) / kYScale;
    *o++ = ball_.z - ball_.prev_z;
  }
}

void FootballEnv::WriteState(absl::Span<float> out) const {
  CADP_CHECK(static_cast<int>(out.size()) == spec_.state_size);
  float* s = out.data();
  const int n = scenario_.n_agents;
  for (int i = 0; i < n; ++i) {
    const Player& q = players_[agent_player(i)];
    *s++ = q.x / kXScale;
    *s++ = q.y / kYScale;
  }
  for (int i = 0; i < n; ++i) {
    const Player& q = players_[agent_player(i)];
    *s++ = (q.x - q.prev_x) / kXScale;
    *s++ = (q.y - q.prev_y) / kYScale;
  }
  for (int k : scenario_.observed_right) {
    const Player& q = players_[right_player(k)];
    *s++ = q.x / kXScale;
    *s++ = q.y / kYScale;
  }
  for (int k : scenario_.observed_right) {
    const Player& q = players_[right_player(k)];
    *s++ = (q.x - q.prev_x) / kXScale;
    *s++ = (q.y - q.prev_y) / kYScale;
  }
  *s++ = ball_.x / kXScale;
  *s++ = ball_.y / kYScale;
  *s++ = ball_.z;
  *s++ = (ball_.x - ball_.prev_x) / kXScale;
  *s++ = (ball_.y - ball_.prev_y) / kYScale;
  *s++ = ball_.z - ball_.prev_z;
}

void FootballEnv::WriteAvailActions(absl::Span<uint8_t> out) const {
  CADP_CHECK(static_cast<int>(out.size()) == spec_.n_agents * kNumActions);
  std::fill(out.begin(), out.end(), uint8_t{1});  // the wrapper: every action, always
}

std::optional<Frame> FootballEnv::CurrentFrame() const {
  Frame frame;
  frame.episode_step = episode_step();
  frame.map_width = 2 * kRimX;
  frame.map_height = 2 * kRimY;
  frame.units.reserve(n_players_ + 1);
  for (int p = 0; p < n_players_; ++p) {
    const Player& pl = players_[p];
    UnitFrame f;
    f.team = pl.left ? 0 : 1;
    f.unit_type = pl.brain == Brain::kAgent
                      ? absl::StrCat("agent_", p - (n_left_ - scenario_.n_agents))
                      : RoleName(pl.role);
    f.x = pl.x + kRimX;
    f.y = pl.y + kRimY;
    f.alive = true;
    frame.units.push_back(std::move(f));
  }
  UnitFrame b;
  b.team = 2;
  b.unit_type = "ball";
  b.x = ball_.x + kRimX;
  b.y = ball_.y + kRimY;
  b.alive = true;
  b.target = owner_;
  frame.units.push_back(std::move(b));
  return frame;
}

// ---------------------------------------------------------------------------------------------
// The step: actions, ten substeps, episode ends (section 11) and reward.

StepResult FootballEnv::DoStep(absl::Span<const int32_t> actions) {
  for (Player& pl : players_) {
    pl.prev_x = pl.x;
    pl.prev_y = pl.y;
  }
  ball_.prev_x = ball_.x;
  ball_.prev_y = ball_.y;
  ball_.prev_z = ball_.z;
  for (int i = 0; i < scenario_.n_agents; ++i) ApplyAction(i, actions[i]);
  Decide();
  for (int k = 0; k < kSubsteps && !end_.any(); ++k) {
    Substep(k);
    Perceive();
  }
  first_step_ = false;

  // The wrapper's own-half rule (check_if_done): the ball or any controlled player at x < 0.
  if (options_.end_on_own_half && !end_.any()) {
    bool own_half = ball_.x < 0;
    for (int i = 0; i < scenario_.n_agents; ++i) own_half |= players_[agent_player(i)].x < 0;
    end_.own_half = own_half;
  }
  const bool at_limit = episode_step() + 1 >= spec_.episode_limit;
  StepResult r;
  r.reward = StepReward(end_, at_limit);
  r.terminated = end_.any();
  r.info.values = {end_.goal ? 1.0 : 0.0, end_.conceded ? 1.0 : 0.0, end_.out_of_play ? 1.0 : 0.0,
                   end_.possession_change ? 1.0 : 0.0, end_.own_half ? 1.0 : 0.0};
  return r;
}

float FootballEnv::StepReward(const EndFlags& end, bool at_limit) {
  switch (options_.reward) {
    case RewardKind::kWrapper:
      // gfootball.py step: +100 when the agents' scoring rewards sum above 0, else -1 on a
      // terminal step (including the time limit) and 0 otherwise.
      if (end.goal) return options_.reward_win;
      return (end.any() || at_limit) ? options_.reward_defeat : 0.0f;
    case RewardKind::kScoring:
      return end.goal ? 1.0f : end.conceded ? -1.0f : 0.0f;
    case RewardKind::kCheckpoints: {
      // GRF's CheckpointRewardWrapper, per agent, then averaged: +0.1 for each ring of
      // distance to (1, 0) (0.99 - k 0.8/9 env units, k = 0..9) first reached while the agent's
      // own player owns the ball; a goal pays the rings not yet collected.
      float total = 0;
      for (int i = 0; i < scenario_.n_agents; ++i) {
        const int p = agent_player(i);
        float r = end.goal ? 1.0f : end.conceded ? -1.0f : 0.0f;
        if (end.goal) {
          r += 0.1f * static_cast<float>(10 - checkpoints_[i]);
          checkpoints_[i] = 10;
        } else if (owner_ == p) {
          // GRF measures the ball's distance to the goal (o['ball']), the owner's ball here.
          const float dx = ball_.x / kXScale - 1.0f, dy = ball_.y / kYScale;
          const float d = std::sqrt(dx * dx + dy * dy);
          while (checkpoints_[i] < 10 &&
                 d <= 0.99f - static_cast<float>(checkpoints_[i]) * 0.8f / 9.0f) {
            ++checkpoints_[i];
            r += 0.1f;
          }
        }
        total += r;
      }
      return total / static_cast<float>(scenario_.n_agents);
    }
  }
  return 0;
}

// ---------------------------------------------------------------------------------------------
// Registration.

absl::StatusOr<std::unique_ptr<FootballEnv>> MakeFootballEnv(const FootballScenario& scenario,
                                                             const EnvironmentOptions& options,
                                                             uint64_t seed) {
  ASSIGN_OR_RETURN(FootballOptions parsed, ParseFootballOptions(options));
  return std::make_unique<FootballEnv>(scenario, parsed, seed);
}

void RegisterFootballScenarios() {
  for (const FootballScenario& s : FootballScenarios()) {
    const FootballScenario* scenario = &s;
    RegisterEnvironment(
        ScenarioInfo{"football/" + s.name, s.description, FootballOptionInfos(), std::nullopt},
        [scenario](const EnvironmentOptions& options,
                   uint64_t seed) -> absl::StatusOr<std::unique_ptr<Environment>> {
          ASSIGN_OR_RETURN(std::unique_ptr<FootballEnv> env,
                           MakeFootballEnv(*scenario, options, seed));
          return std::unique_ptr<Environment>(std::move(env));
        });
  }
}

}  // namespace cadp::football
