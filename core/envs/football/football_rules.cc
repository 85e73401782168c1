// The football environment's rules of play (football-sim.md section 15, R2-R11): actions, the
// players' decisions and kinematics, the ball integrator, possession, passes, shots, tackles and
// the keeper's saves. Declared in football_env.h.
#include <algorithm>
#include <cmath>

#include "core/envs/football/football_env.h"

namespace cadp::football {
namespace {

constexpr float kPi = 3.14159265358979f;
constexpr float kDeg = kPi / 180.0f;
constexpr float kWalk = 5.0f, kDribbleSpeed = 3.5f, kSprintSpeed = 8.0f;
constexpr float kSprintWithBall = 7.0f;  // section 2.1: x0.92 in ball-touch animations
constexpr float kPlayerRadius = 0.4f;
constexpr float kDiag = 0.70710678f;
// Unit stick vectors of actions 1..8 (left = -x, top = -y).
constexpr float kDirX[9] = {0, -1, -kDiag, 0, kDiag, 1, kDiag, 0, -kDiag};
constexpr float kDirY[9] = {0, 0, -kDiag, -1, -kDiag, 0, kDiag, 1, kDiag};
// The box (keeper hands): 16.5 m deep, |Y| <= 20.15.
constexpr float kBoxDepth = 16.5f, kBoxHalfWidth = 20.15f;

float Len(float x, float y) { return std::sqrt(x * x + y * y); }
float Clamp(float v, float lo, float hi) { return std::min(std::max(v, lo), hi); }
float Clamp01(float v) { return Clamp(v, 0.0f, 1.0f); }
// The unsigned angle between two non-zero vectors.
float Angle(float ax, float ay, float bx, float by) {
  return std::abs(std::atan2(ax * by - ay * bx, ax * bx + ay * by));
}

// Section 5: the power gauge after `steps` held steps of 100 ms.
float Gauge(int steps) { return Clamp01((100.0f * steps - 60.0f) / 940.0f); }

// Section 9.3: the role's mindset (laziness and hunting radius).
float Mindset(Role r) {
  switch (r) {
    case Role::kGoalkeeper:
    case Role::kCentreBack:
      return 0.0f;
    case Role::kFullBack:
    case Role::kDefensiveMid:
      return 0.25f;
    case Role::kCentralMid:
    case Role::kWideMid:
      return 0.5f;
    case Role::kAttackingMid:
      return 0.75f;
    case Role::kCentreForward:
      return 1.0f;
  }
  return 0.5f;
}

// Section 9.1: the radius within which a defender hunts the carrier, with the right team's 0.72.
float HuntRadius(float mindset, float avg_speed) {
  return (10.0f + 10.0f * (1.0f - mindset)) * (0.5f + 0.5f * (1.0f - avg_speed / 8.0f)) * 0.72f;
}

bool InBox(float x, float y, bool right_goal) {
  return (right_goal ? x >= 55.0f - kBoxDepth : x <= -55.0f + kBoxDepth) &&
         std::abs(y) <= kBoxHalfWidth;
}

void SetWant(Player& pl, float tx, float ty, float max_speed) {
  const float dx = tx - pl.x, dy = ty - pl.y, d = Len(dx, dy);
  if (d < 0.05f) {
    pl.want_vx = pl.want_vy = 0;
    return;
  }
  // Arrival as GRF's AI: 2.6 x the distance, capped.
  const float speed = std::min(2.6f * d, max_speed);
  pl.want_vx = dx / d * speed;
  pl.want_vy = dy / d * speed;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Actions (R5).

void FootballEnv::ApplyAction(int agent, int action) {
  Player& pl = players_[agent_player(agent)];
  const bool button = action >= kLongPass && action <= kShot;
  // A held button is released by any other action: the kick happens in this step.
  if (pl.held_button >= 0 && action != pl.held_button) {
    pl.pending_button = pl.held_button;
    pl.pending_steps = pl.held_steps;
    pl.held_button = -1;
  }
  if (button) {
    if (action == pl.held_button) {
      if (++pl.held_steps >= 5) {  // fires on its own after 5 held steps
        pl.pending_button = action;
        pl.pending_steps = pl.held_steps;
        pl.held_button = -1;
      }
    } else {
      pl.held_button = action;
      pl.held_steps = 1;
    }
    return;
  }
  switch (action) {
    case kSprint:
      pl.sprint = true;
      break;
    case kReleaseDirection:
      pl.direction = 0;
      break;
    case kReleaseSprint:
      pl.sprint = false;
      break;
    case kDribble:
      pl.dribble = true;
      break;
    case kReleaseDribble:
      pl.dribble = false;
      break;
    // kSliding works only while an opponent owns the ball (section 5); under the wrapper that
    // ends the episode first, so it changes nothing here. kIdle changes nothing by definition.
    default:
      if (action >= kLeft && action <= kBottomLeft) pl.direction = action;
      break;
  }
}

float FootballEnv::DesiredSpeed(const Player& pl) const {
  if (pl.direction == 0) return 0;
  const int p = static_cast<int>(&pl - players_.data());
  if (pl.sprint)
    return std::min({kSprintSpeed, pl.top_speed, owner_ == p ? kSprintWithBall : 99.0f});
  return pl.dribble ? kDribbleSpeed : kWalk;
}

int FootballEnv::Carrier() const { return owner_ >= 0 && players_[owner_].left ? owner_ : -1; }

float FootballEnv::Pressure(int p) const {
  float d = 1e9f;
  for (const Player& q : players_) {
    if (q.left != players_[p].left) d = std::min(d, Len(q.x - players_[p].x, q.y - players_[p].y));
  }
  return Clamp01(1.5f - d);  // 1 within 0.5 m, 0 beyond 1.5 m
}

// ---------------------------------------------------------------------------------------------
// Perception (R9's reaction delay): the right team decides on what it saw 0.14 s ago.

void FootballEnv::Perceive() {
  perception_head_ = (perception_head_ + 1) % static_cast<int>(perception_.size());
  Perception& s = perception_[perception_head_];
  for (int p = 0; p < n_players_; ++p) {
    const Player& pl = players_[p];
    s.x[p] = pl.x;
    s.y[p] = pl.y;
    s.vx[p] = pl.vx;
    s.vy[p] = pl.vy;
  }
  s.bx = ball_.x;
  s.by = ball_.y;
  s.bvx = ball_.vx;
  s.bvy = ball_.vy;
  s.owner = owner_;
}

const Perception& FootballEnv::Seen() const {
  // The ring holds kReactionSubsteps + 1 entries, so the oldest is the one after the newest.
  return perception_[(perception_head_ + 1) % static_cast<int>(perception_.size())];
}

int FootballEnv::SeenCarrier() const {
  const int o = Seen().owner;
  return o >= 0 && players_[o].left ? o : -1;
}

// ---------------------------------------------------------------------------------------------
// Decisions, once per env step.

namespace {

// One 0.1 s step of the prediction: ten substeps, none for a ball at rest on the grass.
void PredictStep(Ball& b) {
  const bool resting = b.vx == 0 && b.vy == 0 && b.z <= kBallRadius && b.vz <= 0.001f;
  for (int s = 0; s < kSubsteps && !resting; ++s) FootballEnv::IntegrateBall(b);
}

bool SameFlight(const Ball& a, const Ball& b) {
  return a.x == b.x && a.y == b.y && a.z == b.z && a.vx == b.vx && a.vy == b.vy && a.vz == b.vz;
}

}  // namespace

void FootballEnv::PredictBall() {
  // A ball that has only flown since the last prediction is where that prediction put it one
  // step on (bit for bit: the same integrator from the same state); then the old prediction
  // holds one step shifted and only its last step is new (10 substeps instead of 300).
  if (pred_valid_ && SameFlight(ball_, pred_[pred_head_])) {
    Ball next = pred_[(pred_head_ + kHorizon - 1) % kHorizon];
    PredictStep(next);
    pred_[pred_head_] = next;  // the consumed step's slot becomes the new last step
    pred_head_ = (pred_head_ + 1) % kHorizon;
    return;
  }
  Ball b = ball_;
  for (int k = 0; k < kHorizon; ++k) {
    PredictStep(b);
    pred_[k] = b;
  }
  pred_head_ = 0;
  pred_valid_ = true;
}

void FootballEnv::ComputeIntercepts() {
  fastest_ = {-1, -1};
  std::array<float, 2> best = {1e9f, 1e9f};
  for (int p = 0; p < n_players_; ++p) {
    const Player& pl = players_[p];
    float t = -1;
    for (int k = 0; k < kHorizon; ++k) {
      const float tk = 0.1f * static_cast<float>(k + 1);
      const Ball& at = predicted(k);
      if (at.z > 0.5f || tk < pl.no_claim) continue;
      const float d = Len(at.x - pl.x, at.y - pl.y) - 1.0f;
      if (d <= std::max(0.0f, tk - 0.1f) * pl.top_speed) {
        t = tk;
        intercept_x_[p] = at.x;
        intercept_y_[p] = at.y;
        break;
      }
    }
    if (t < 0) {
      intercept_x_[p] = predicted(kHorizon - 1).x;
      intercept_y_[p] = predicted(kHorizon - 1).y;
      t = 0.1f * kHorizon + Len(intercept_x_[p] - pl.x, intercept_y_[p] - pl.y) / pl.top_speed;
    }
    intercept_t_[p] = t;
    const int team = pl.left ? 0 : 1;
    if (t < best[team]) {
      best[team] = t;
      fastest_[team] = p;
    }
  }
}

void FootballEnv::Decide() {
  if (owner_ < 0) {
    PredictBall();
    ComputeIntercepts();
  } else {
    fastest_ = {-1, -1};
  }
  for (int p = 0; p < n_players_; ++p) {
    Player& pl = players_[p];
    if (!pl.left && right_idle_) {
      pl.want_vx = pl.want_vy = 0;
      continue;
    }
    switch (pl.brain) {
      case Brain::kAgent:
        DecideAgent(p);
        break;
      case Brain::kKeeper:
        DecideKeeper(p);
        break;
      case Brain::kPresser:
        // The chase of a loose ball starts once the right team has seen it loose.
        if (owner_ < 0 && Seen().owner < 0 && fastest_[1] == p) {
          SetWant(pl, intercept_x_[p], intercept_y_[p], pl.top_speed);
        } else {
          DecidePresser(p);
        }
        break;
      case Brain::kRecoverer:
        DecideRecoverer(p);
        break;
      case Brain::kFormation:
        DecideFormation(p);
        break;
    }
  }
}

void FootballEnv::DecideAgent(int p) {
  Player& pl = players_[p];
  float dx = kDirX[pl.direction], dy = kDirY[pl.direction];
  // Section 5: at the rim the outward component of the stick is dropped.
  if ((pl.x >= kRimX - 0.5f && dx > 0) || (pl.x <= -kRimX + 0.5f && dx < 0)) dx = 0;
  if ((pl.y >= kRimY - 0.5f && dy > 0) || (pl.y <= -kRimY + 0.5f && dy < 0)) dy = 0;
  float speed = DesiredSpeed(pl);
  if (pl.lockout > 0) {
    // After a kick the stick is ignored: keep the current heading, at most walking.
    const float v = Len(pl.vx, pl.vy);
    const float s = std::min(v, kWalk);
    pl.want_vx = v > 0.01f ? pl.vx / v * s : 0;
    pl.want_vy = v > 0.01f ? pl.vy / v * s : 0;
    return;
  }
  // The magnet (R4): the team's fastest interceptor of a moving loose ball is run onto it.
  if (owner_ < 0 && fastest_[0] == p && Len(ball_.vx, ball_.vy) > 0.5f) {
    const float tx = intercept_x_[p] - pl.x, ty = intercept_y_[p] - pl.y, d = Len(tx, ty);
    const float s = std::max(speed, kWalk);
    pl.want_vx = d > 0.05f ? tx / d * s : 0;
    pl.want_vy = d > 0.05f ? ty / d * s : 0;
    return;
  }
  pl.want_vx = dx * speed;
  pl.want_vy = dy * speed;
}

void FootballEnv::DecideKeeper(int p) {
  Player& pl = players_[p];
  if (pl.left) {
    // R11: our keeper stands 10 m off his line while the ball is in the other half (the
    // wrapper ends the episode when it is not).
    SetWant(pl, ball_.x > 0 ? -45.0f : -54.3f, ball_.x > 0 ? 0.0f : Clamp(ball_.y, -3.0f, 3.0f),
            pl.top_speed);
    return;
  }
  const float gx = 55.0f;
  const Perception& v = Seen();
  if (bound_for_goal_) {
    // Section 8.2: sprint to the nearest point of the ball's path, at least 0.4 m off the line.
    const float speed = Len(ball_.vx, ball_.vy);
    float tx = pl.x, ty = pl.y;
    if (speed > 0.1f) {
      const float ux = ball_.vx / speed, uy = ball_.vy / speed;
      const float s = (pl.x - ball_.x) * ux + (pl.y - ball_.y) * uy;
      tx = ball_.x + ux * s;
      ty = ball_.y + uy * s;
    }
    SetWant(pl, std::min(tx, gx - 0.4f), ty, pl.top_speed);
    return;
  }
  if (owner_ < 0 && v.owner < 0 && fastest_[1] == p &&
      InBox(intercept_x_[p], intercept_y_[p], true)) {
    SetWant(pl, intercept_x_[p], intercept_y_[p], pl.top_speed);
    return;
  }
  // Section 8.1: the anchor is where the bisector of the ball-to-posts angle meets the line
  // 0.7 m in front of the goal, clamped to the goal's width.
  const float ax = gx - 0.7f - v.bx;
  float u1x = gx - v.bx, u1y = -kGoalHalfWidth - v.by;
  float u2x = gx - v.bx, u2y = kGoalHalfWidth - v.by;
  const float l1 = std::max(Len(u1x, u1y), 1e-3f), l2 = std::max(Len(u2x, u2y), 1e-3f);
  const float bx = u1x / l1 + u2x / l2, by = u1y / l1 + u2y / l2;
  float anchor_y = v.by;
  if (bx > 1e-3f) anchor_y = v.by + by * (ax / bx);
  anchor_y = Clamp(anchor_y, -kGoalHalfWidth, kGoalHalfWidth);
  const float anchor_x = gx - 0.7f;
  // Stand 0.7 m from the anchor towards the ball (the opponent has it: bias ~0).
  float dx = v.bx - anchor_x, dy = v.by - anchor_y;
  float d = std::max(Len(dx, dy), 1e-3f);
  float tx = anchor_x + dx / d * 0.7f, ty = anchor_y + dy / d * 0.7f;
  const int c = SeenCarrier();
  if (c >= 0) {
    // Coming out: the carrier (0.32 s ahead, blended half with the ball) is to be met at a
    // shooting point 20 m from goal; if no outfielder of ours beats him there by 1 m, rush.
    const float cx = 0.5f * (v.x[c] + 0.32f * v.vx[c]) + 0.5f * v.bx;
    const float cy = 0.5f * (v.y[c] + 0.32f * v.vy[c]) + 0.5f * v.by;
    const float gcx = cx - gx, gcy = cy, gd = std::max(Len(gcx, gcy), 1e-3f);
    const float sx = gd > 20.0f ? gx + gcx / gd * 20.0f : cx;
    const float sy = gd > 20.0f ? gcy / gd * 20.0f : cy;
    const float carrier_to_s = Len(sx - v.x[c], sy - v.y[c]);
    bool covered = false;
    for (int q = n_left_; q < n_players_; ++q) {
      const Player& o = players_[q];
      if (o.brain == Brain::kKeeper) continue;
      const bool goal_side = Len(o.x - gx, o.y) < Len(v.x[c] - gx, v.y[c]);
      if (goal_side && Len(sx - o.x, sy - o.y) + 1.0f < carrier_to_s) covered = true;
    }
    if (!covered) {
      // Rush to 0.5 m short of the ball, damped by up to 70% when a second attacker within 24 m
      // of goal is unmarked (the commit-then-square dynamic of 3 vs 1).
      float damp = 0;
      const float primary = Len(v.x[c] - gx, v.y[c]);
      for (int i = 0; i < scenario_.n_agents; ++i) {
        const int a = agent_player(i);
        if (a == c) continue;
        const float sd = Len(v.x[a] - gx, v.y[a]);
        if (sd > 24.0f) continue;
        bool marked = false;
        for (int q = n_left_; q < n_players_; ++q) {
          if (players_[q].brain != Brain::kKeeper &&
              Len(players_[q].x - v.x[a], players_[q].y - v.y[a]) < 3.0f) {
            marked = true;
          }
        }
        if (!marked) damp = std::max(damp, 0.7f * Clamp01(primary / std::max(sd, 1.0f)));
      }
      dx = v.bx - pl.x;
      dy = v.by - pl.y;
      d = std::max(Len(dx, dy), 1e-3f);
      const float rx = v.bx - dx / d * 0.5f, ry = v.by - dy / d * 0.5f;
      tx = tx + (rx - tx) * (1.0f - damp);
      ty = ty + (ry - ty) * (1.0f - damp);
    }
  }
  SetWant(pl, std::min(tx, gx), ty, pl.top_speed);
}

void FootballEnv::DecidePresser(int p) {
  Player& pl = players_[p];
  const Perception& v = Seen();
  const int c = SeenCarrier();
  const float gx = 55.0f;
  if (c < 0) {
    // Not a carrier of theirs and not our chase: hold between the ball and the goal.
    SetWant(pl, 0.5f * (v.bx + gx), 0.5f * v.by, pl.top_speed);
    return;
  }
  // Section 9.1: mark the most dangerous attacker (danger falls with the distance to P*, a point
  // 2 m in front of goal pulled 20% towards the ball; the carrier gets +0.05, about 5.5 m).
  const float px = 0.8f * (gx - 2.0f) + 0.2f * v.bx, py = 0.2f * v.by;
  int marked = c;
  float best = -1e9f;
  for (int i = 0; i < scenario_.n_agents; ++i) {
    const int a = agent_player(i);
    const float danger =
        (1.0f - Len(v.x[a] - px, v.y[a] - py) / 110.0f) * 0.95f + (a == c ? 0.05f : 0);
    if (danger > best) {
      best = danger;
      marked = a;
    }
  }
  const float cx = v.x[c], cy = v.y[c], cvx = v.vx[c], cvy = v.vy[c];
  const float h = HuntRadius(Mindset(pl.role), pl.avg_speed);
  const float gdx = gx - cx, gdy = -cy, gd = std::max(Len(gdx, gdy), 1e-3f);
  const float ux = gdx / gd, uy = gdy / gd;
  if (Len(v.bx - pl.x, v.by - pl.y) < 2.5f) {
    SetWant(pl, v.bx + 0.15f * v.bvx, v.by + 0.15f * v.bvy, pl.top_speed);
    return;
  }
  if (Len(cx - pl.x, cy - pl.y) < h) {
    // Hunting (section 9.1): the point of the carrier-goal line as far from the defender as
    // from the carrier, 0.8 m further goal-wards, 0.14 s of the carrier's run ahead.
    const float rx = pl.x - cx, ry = pl.y - cy, along = rx * ux + ry * uy;
    const float s = along > 0.1f ? std::min((rx * rx + ry * ry) / (2.0f * along), gd) : 0.0f;
    SetWant(pl, cx + ux * (s + 0.8f) + 0.14f * cvx, cy + uy * (s + 0.8f) + 0.14f * cvy,
            pl.top_speed);
    return;
  }
  if (marked == c) {
    // The defend point: on the carrier-goal line, max(0.4, distance - 24) m from him.
    const float s = std::max(0.4f, gd - 24.0f);
    SetWant(pl, cx + ux * s, cy + uy * s, pl.top_speed);
    return;
  }
  const float mx = v.x[marked], my = v.y[marked];
  const float mdx = gx - mx, mdy = -my, md = std::max(Len(mdx, mdy), 1e-3f);
  const float s = std::max(0.4f, md - 8.0f);
  SetWant(pl, mx + mdx / md * s, my + mdy / md * s, pl.top_speed);
}

void FootballEnv::DecideRecoverer(int p) {
  Player& pl = players_[p];
  const Perception& v = Seen();
  if (owner_ < 0 && v.owner < 0 && fastest_[1] == p) {
    SetWant(pl, intercept_x_[p], intercept_y_[p], pl.top_speed);
    return;
  }
  const int c = SeenCarrier();
  const float mindset = Mindset(pl.role);
  if (c >= 0) {
    // R10: within the hunt radius, the two right outfielders closest to the carrier press.
    const float dc = Len(v.x[c] - pl.x, v.y[c] - pl.y);
    if (dc < HuntRadius(mindset, pl.avg_speed)) {
      int closer = 0;
      for (int q = n_left_; q < n_players_; ++q) {
        if (q == p || players_[q].brain == Brain::kKeeper) continue;
        if (Len(v.x[c] - players_[q].x, v.y[c] - players_[q].y) < dc) ++closer;
      }
      if (closer < 2) {
        DecidePresser(p);
        return;
      }
    }
  }
  const float ax = c >= 0 ? v.x[c] : v.bx, ay = c >= 0 ? v.y[c] : v.by;
  const float tx = std::min(50.0f, v.bx + 4.0f + 12.0f * (1.0f - mindset));
  const float ty = 0.6f * pl.start_y + 0.3f * v.by;
  // Section 9.3's laziness: slower the further from the action, never under 3.5 m/s.
  const float lazy = Clamp01((Len(ax - pl.x, ay - pl.y) - 20.0f) / 45.0f) * (0.5f + 0.5f * mindset);
  SetWant(pl, tx, ty, std::min(pl.top_speed, std::max(8.0f * (1.0f - lazy), 3.5f)));
}

void FootballEnv::DecideFormation(int p) {
  Player& pl = players_[p];
  if (owner_ < 0 && fastest_[0] == p && Len(ball_.vx, ball_.vy) > 0.5f) {
    SetWant(pl, intercept_x_[p], intercept_y_[p], pl.top_speed);
    return;
  }
  // R1/R11: the slot follows the ball up the pitch.
  SetWant(pl, pl.start_x + 0.6f * std::max(0.0f, ball_.x - 14.0f), pl.start_y, kWalk);
}

// ---------------------------------------------------------------------------------------------
// Kinematics (R2).

void FootballEnv::MovePlayer(Player& pl, bool frozen) {
  if (frozen) {
    pl.vx = pl.vy = 0;
    return;
  }
  const float ws = Len(pl.want_vx, pl.want_vy);
  const float v = Len(pl.vx, pl.vy);
  bool turned = false;
  if (v > 1.8f && ws > 1.8f) {
    // Section 2.2: the heading turns at most 0.0128 pi / (v/8 + 0.01) rad per 10 ms; with the
    // ball at a sprint, 22.5 degrees per 0.3 s. A sharper turn brakes.
    float max_turn = 0.0128f * kPi / (v / 8.0f + 0.01f);
    const int p = static_cast<int>(&pl - players_.data());
    if (owner_ == p && pl.sprint && v > 4.2f) max_turn = std::min(max_turn, 22.5f * kDeg / 30.0f);
    const float cross = pl.vx * pl.want_vy - pl.vy * pl.want_vx;
    const float dot = pl.vx * pl.want_vx + pl.vy * pl.want_vy;
    const float angle = std::atan2(cross, dot);
    if (std::abs(angle) > max_turn) {
      const float a = angle > 0 ? max_turn : -max_turn;
      const float c = std::cos(a), s = std::sin(a);
      const float nv = std::max(v - 0.3f, 0.0f) / v;
      const float nx = (pl.vx * c - pl.vy * s) * nv, ny = (pl.vx * s + pl.vy * c) * nv;
      pl.vx = nx;
      pl.vy = ny;
      turned = true;
    }
  }
  if (!turned) {
    float dvx = pl.want_vx - pl.vx, dvy = pl.want_vy - pl.vy;
    const float dv = Len(dvx, dvy);
    float cap = 0.3f;  // braking
    if (ws > v) {
      cap = 0.33f;
      if (v > 1.8f) {
        const float r = Clamp01((v - 1.8f) / (pl.top_speed - 1.8f));
        cap = std::min(cap, 11.0f * (1.0f - std::pow(r, 1.8f)) * 0.865f * kDt);
      }
    }
    if (dv > cap) {
      dvx *= cap / dv;
      dvy *= cap / dv;
    }
    pl.vx += dvx;
    pl.vy += dvy;
  }
  pl.x += pl.vx * kDt;
  pl.y += pl.vy * kDt;
  if (std::abs(pl.x) > kRimX) {
    pl.x = std::copysign(kRimX, pl.x);
    pl.vx = 0;
  }
  if (std::abs(pl.y) > kRimY) {
    pl.y = std::copysign(kRimY, pl.y);
    pl.vy = 0;
  }
  const float nv = Len(pl.vx, pl.vy);
  if (nv > 1.8f) {
    pl.fx = pl.vx / nv;
    pl.fy = pl.vy / nv;
  } else {
    // Slow: turn at 2 pi rad/s towards the ball, or towards the opponent goal with dribble held.
    float tx = ball_.x - pl.x, ty = ball_.y - pl.y;
    if (pl.dribble && pl.brain == Brain::kAgent) {
      tx = (pl.left ? 55.0f : -55.0f) - pl.x;
      ty = -pl.y;
    }
    if (Len(tx, ty) > 0.3f) {
      const float angle = std::atan2(pl.fx * ty - pl.fy * tx, pl.fx * tx + pl.fy * ty);
      const float a = Clamp(angle, -2.0f * kPi * kDt, 2.0f * kPi * kDt);
      const float c = std::cos(a), s = std::sin(a);
      const float nx = pl.fx * c - pl.fy * s, ny = pl.fx * s + pl.fy * c;
      pl.fx = nx;
      pl.fy = ny;
    }
  }
  pl.avg_speed += 0.01f * (nv - pl.avg_speed);  // about a second's average
}

void FootballEnv::Separate() {
  // Soft discs of radius 0.4 m pushed apart (no falls).
  const float min_d = 2 * kPlayerRadius;
  for (int a = 0; a < n_players_; ++a) {
    for (int b = a + 1; b < n_players_; ++b) {
      Player& p = players_[a];
      Player& q = players_[b];
      float dx = q.x - p.x, dy = q.y - p.y;
      const float d2 = dx * dx + dy * dy;
      if (d2 >= min_d * min_d) continue;
      float d = std::sqrt(d2);
      if (d < 1e-4f) {  // coincident (the counterattack's LB and RB start on one spot)
        dx = 0;
        dy = 1;
        d = 1;
        const float push = 0.5f * min_d;
        p.y -= push * 0.5f;
        q.y += push * 0.5f;
        continue;
      }
      // The ball carrier holds his line against opponents (his momentum shoves them aside);
      // otherwise both give way equally.
      float wa = 0.5f, wb = 0.5f;
      if (p.left != q.left && a == owner_) {
        wa = 0;
        wb = 1;
      } else if (p.left != q.left && b == owner_) {
        wa = 1;
        wb = 0;
      }
      const float push = (min_d - d) / d;
      p.x -= dx * push * wa;
      p.y -= dy * push * wa;
      q.x += dx * push * wb;
      q.y += dy * push * wb;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The ball (R3): GRF's constants, no spin.

void FootballEnv::IntegrateBall(Ball& b) {
  b.vz -= 9.81f * kDt;
  const float speed = std::sqrt(b.vx * b.vx + b.vy * b.vy + b.vz * b.vz);
  if (speed > 0) {
    const float scale = std::max(speed - 0.015f * speed * speed * kDt, 0.0f) / speed;
    b.vx *= scale;
    b.vy *= scale;
    b.vz *= scale;
  }
  b.x += b.vx * kDt;
  b.y += b.vy * kDt;
  b.z += b.vz * kDt;
  if (b.z < kBallRadius) {
    b.z = kBallRadius;
    if (b.vz < 0) b.vz = std::max(0.62f * std::abs(b.vz) - 0.06f, 0.0f);
  }
  if (b.z < kBallRadius + 0.025f) {
    // Grass contact fades out over 0.025 m of clearance.
    const float contact = Clamp01(1.0f - (b.z - kBallRadius) / 0.025f);
    const float g = contact >= 1.0f ? 1.0f : std::pow(contact, 0.7f);
    float vh = std::sqrt(b.vx * b.vx + b.vy * b.vy);
    if (vh > 0) {
      const float nh = std::max(vh - 0.04f * g * vh * vh * kDt - 1.6f * g * kDt, 0.0f);
      b.vx *= nh / vh;
      b.vy *= nh / vh;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Substep: kicks, movement, the ball, the lines, saves, claims and tackles.

void FootballEnv::Substep(int k) {
  if (k == 2) {
    // R5: a released button kicks 0.03 s into the step; without the ball it is kept for a
    // one-touch kick on the claim (2 s), and dropped while an opponent or a teammate has it.
    for (int i = 0; i < scenario_.n_agents; ++i) {
      const int p = agent_player(i);
      Player& pl = players_[p];
      if (pl.pending_button < 0) continue;
      if (owner_ == p) {
        Kick(p, pl.pending_button, pl.pending_steps);
      } else if (owner_ < 0) {
        pl.buffered_button = pl.pending_button;
        pl.buffered_steps = pl.pending_steps;
        pl.buffer_left = 2.0f;
      }
      pl.pending_button = -1;
    }
  }
  for (Player& pl : players_) MovePlayer(pl, first_step_);
  Separate();
  const float bx0 = ball_.x, by0 = ball_.y, bz0 = ball_.z;
  if (owner_ >= 0) {
    Player& o = players_[owner_];
    // R4's looseness: sprinting with the ball knocks it 0.1 s loose every 0.4 s.
    if (o.brain == Brain::kAgent && o.sprint && Len(o.vx, o.vy) > 4.2f) {
      o.sprint_touch += kDt;
      if (o.sprint_touch >= 0.4f) {
        o.sprint_touch = 0;
        const float extra = static_cast<float>(rng().Uniform(0.0, 1.5));
        ball_.vx = o.vx + o.fx * extra;
        ball_.vy = o.vy + o.fy * extra;
        ball_.vz = 0;
        o.no_claim = 0.1f;
        owner_ = -1;
      }
    }
  }
  if (owner_ >= 0) {
    PinBall();
  } else {
    IntegrateBall(ball_);
  }
  // Section 1: the segment of this substep against the goal mouths and the lines.
  for (int side = -1; side <= 1; side += 2) {
    const float line = side * kGoalLineX;
    if ((bx0 - line) * (ball_.x - line) <= 0 && std::abs(ball_.x) >= kGoalLineX) {
      const float t = std::abs(ball_.x - bx0) > 1e-6f ? (line - bx0) / (ball_.x - bx0) : 1.0f;
      const float yc = by0 + t * (ball_.y - by0), zc = bz0 + t * (ball_.z - bz0);
      if (std::abs(yc) < kGoalHalfWidth && zc < kGoalHeight) {
        (side > 0 ? end_.goal : end_.conceded) = true;
      } else {
        end_.out_of_play = true;
      }
      return;
    }
  }
  if (std::abs(ball_.y) > kSideLineY) {
    end_.out_of_play = true;
    return;
  }
  if (owner_ < 0 && !right_idle_) {
    // Section 8.2: bound for the right goal when the straight path crosses |Y| < 4.3.
    bool bound = false;
    if (ball_.vx > 0.5f) {
      const float t = (kGoalLineX - ball_.x) / ball_.vx;
      bound = t < 4.0f && std::abs(ball_.y + ball_.vy * t) < 4.3f;
    }
    if (bound && !bound_for_goal_) {
      bound_judged_ = false;
      bound_keeper_x_ = players_[right_player(0)].x;
      bound_keeper_y_ = players_[right_player(0)].y;
      bound_reach_scale_ = static_cast<float>(rng().Uniform(0.75, 1.25));  // the dive's quality
    }
    bound_time_ = bound ? bound_time_ + kDt : 0;
    bound_for_goal_ = bound;
    if (bound && !bound_judged_) {
      KeeperSave();
      if (end_.any()) return;
    }
  }
  if (owner_ < 0) {
    ClaimLooseBall();
  } else if (!right_idle_) {
    Tackles();
  }
  for (Player& pl : players_) {
    pl.lockout = std::max(0.0f, pl.lockout - kDt);
    pl.no_claim = std::max(0.0f, pl.no_claim - kDt);
    if (pl.buffered_button >= 0) {
      pl.buffer_left -= kDt;
      if (pl.buffer_left <= 0) pl.buffered_button = -1;
    }
  }
  shot_age_ += kDt;
}

void FootballEnv::PinBall() {
  // R4: the owner carries the ball at his feet, further ahead the faster he runs.
  const Player& o = players_[owner_];
  const float lead = 0.45f + 0.06f * Len(o.vx, o.vy);
  ball_.x = o.x + o.fx * lead;
  ball_.y = o.y + o.fy * lead;
  ball_.z = kBallRadius;
  ball_.vx = o.vx;
  ball_.vy = o.vy;
  ball_.vz = 0;
}

void FootballEnv::TakeOwnership(int p) {
  owner_ = p;
  const int team = players_[p].left ? 0 : 1;
  // Section 11.1: a change of the owning team from the last non-loose owner ends the episode.
  if (last_owner_team_ >= 0 && team != last_owner_team_) end_.possession_change = true;
  last_owner_team_ = team;
  last_toucher_ = p;
  bound_for_goal_ = false;
  bound_time_ = 0;
  Player& pl = players_[p];
  pl.sprint_touch = 0;
  PinBall();
  if (pl.buffered_button >= 0 && !end_.any()) {  // the one-touch kick of a buffered press
    const int button = pl.buffered_button;
    pl.buffered_button = -1;
    Kick(p, button, pl.buffered_steps);
  }
}

void FootballEnv::ClaimLooseBall() {
  if (ball_.z > 0.5f) return;
  int best = -1;
  float best_d = 1e9f;
  for (int p = 0; p < n_players_; ++p) {
    const Player& pl = players_[p];
    if (pl.no_claim > 0 || (!pl.left && right_idle_)) continue;
    const bool keeper = pl.brain == Brain::kKeeper && !pl.left;
    // R8: a ball bound for goal meets the right keeper through the save rule alone.
    if (keeper && bound_for_goal_) continue;
    const float fx = pl.x + 0.1f * pl.fx, fy = pl.y + 0.1f * pl.fy;
    const float d = Len(ball_.x - fx, ball_.y - fy);
    // The right keeper's hands: any other loose ball within 1.2 m in his box is his.
    const bool hands = keeper && InBox(pl.x, pl.y, true);
    if (d <= (hands ? 1.2f : 1.0f) && d < best_d) {
      best = p;
      best_d = d;
    }
  }
  if (best < 0) return;
  Player& pl = players_[best];
  const float rel = std::sqrt((ball_.vx - pl.vx) * (ball_.vx - pl.vx) +
                              (ball_.vy - pl.vy) * (ball_.vy - pl.vy) + ball_.vz * ball_.vz);
  const bool hands = pl.brain == Brain::kKeeper && !pl.left && InBox(pl.x, pl.y, true);
  // R4's trap covers 6-20 m/s of relative speed; a faster ball goes past an outfielder's feet
  // untouched [DES: R4 gives no rule above 20 m/s, and GRF allows possession at <= 6 m/s only].
  if (!hands && rel > 20.0f) return;
  // Certain up to 6 m/s, then harder with speed and worse control.
  const float p_trap = (hands || rel <= 6.0f)
                           ? 1.0f
                           : Clamp01(1.0f - 0.03f * (rel - 6.0f) * (1.0f - 0.5f * pl.ball_control));
  if (p_trap >= 1.0f || rng().Uniform() < p_trap) {
    if (hands && rel > 6.0f) ++events_.keeper_hands;
    TakeOwnership(best);
    return;
  }
  // A failed trap deflects the ball at 0.3 x its speed, up to 45 degrees off; he gets one try
  // per pass-by [DES: 0.3 s before he may claim again].
  ++events_.trap_fails;
  const float a = static_cast<float>(rng().Uniform(-45.0, 45.0)) * kDeg;
  const float c = std::cos(a), s = std::sin(a);
  const float nx = (ball_.vx * c - ball_.vy * s) * 0.3f, ny = (ball_.vx * s + ball_.vy * c) * 0.3f;
  ball_.vx = nx;
  ball_.vy = ny;
  ball_.vz *= 0.3f;
  pl.no_claim = 0.3f;
  last_toucher_ = best;
}

void FootballEnv::Tackles() {
  const int c = Carrier();
  if (c < 0) return;
  const Player& cp = players_[c];
  for (int q = n_left_; q < n_players_; ++q) {
    const Player& d = players_[q];
    const float bx = ball_.x - d.x, by = ball_.y - d.y, bd = Len(bx, by);
    if (bd > 1.1f) continue;
    // The duel test (section 9.2): not behind the carrier with respect to the ball.
    const float dcx = cp.x - d.x, dcy = cp.y - d.y, dcd = std::max(Len(dcx, dcy), 1e-3f);
    const float cbx = ball_.x - cp.x, cby = ball_.y - cp.y, cbd = std::max(Len(cbx, cby), 1e-3f);
    const float dot = (dcx * cbx + dcy * cby) / (dcd * cbd);
    if (1.0f - (0.5f * dot + 0.5f) < 0.2f) continue;
    // R9: a hazard of 2.5 per second, lower against dribbling, higher against sprinting, lower
    // from behind the carrier's front.
    float rate = 2.5f;
    if (cp.brain == Brain::kAgent && cp.sprint) {
      rate *= 1.4f;
    } else if (cp.brain == Brain::kAgent && cp.dribble) {
      rate *= 0.4f;
    }
    if (Angle(cp.fx, cp.fy, d.x - cp.x, d.y - cp.y) > 0.5f * kPi) rate *= 0.3f;
    if (rng().Uniform() >= rate * kDt) continue;
    const float ux = bd > 1e-3f ? bx / bd : 1.0f, uy = bd > 1e-3f ? by / bd : 0.0f;
    ball_.vx = ux * 4.0f;
    ball_.vy = uy * 4.0f;
    ball_.vz = static_cast<float>(rng().Uniform(0.5, 1.5));
    owner_ = -1;
    players_[c].no_claim = 0.3f;  // [DES] the tackled carrier is off balance
    last_toucher_ = q;
    ++events_.tackles;
    return;
  }
}

void FootballEnv::KeeperSave() {
  const int k = right_player(0);
  Player& kp = players_[k];
  if (kp.brain != Brain::kKeeper || kp.no_claim > 0) return;
  // R8 judges the shot where its 2D path comes closest to where the keeper stood when it was
  // first bound for goal (his run towards the path is the dive's approach, not extra reach), or
  // on the last substep before the line if that comes first.
  const float v = Len(ball_.vx, ball_.vy);
  if (v < 0.1f) return;
  const float ux = ball_.vx / v, uy = ball_.vy / v;
  const float kx = bound_keeper_x_ - ball_.x, ky = bound_keeper_y_ - ball_.y;
  const float ahead = kx * ux + ky * uy;  // how far along the path the closest point still is
  const bool at_line = ball_.x + ball_.vx * kDt >= kGoalLineX;
  if (ahead > v * kDt && !at_line) return;
  const float r = std::abs(kx * uy - ky * ux);  // the keeper's distance from the path
  ++events_.keeper_checks;
  bound_judged_ = true;  // one judgement per shot
  // R8's reach [DES, calibrated with T4]: 2.0 m for a ball on him within 0.25 s (a reflex dive),
  // growing to 4.2 m with 0.8 s of warning, times a dive quality drawn in [0.75, 1.25] per shot.
  // The spec's starting point, 0.9 + 2.6 clamp((t - 0.25) / 0.35), let every 11 m shot in (1.00
  // against 0.60-0.80) and stopped 20 m ones (0.02 against 0.10-0.30).
  const float reach = bound_reach_scale_ * (2.0f + 2.2f * Clamp01((bound_time_ - 0.25f) / 0.55f));
  if (r > reach || ball_.z >= 2.4f) return;
  const float speed = std::sqrt(ball_.vx * ball_.vx + ball_.vy * ball_.vy + ball_.vz * ball_.vz);
  if (speed < 18.0f || shot_age_ > 1.0f) {
    ++events_.catches;
    TakeOwnership(k);  // a catch: the right team has the ball
    return;
  }
  // A parry: loose, away from goal within 60 degrees, at 0.3 |v| + 2.5 |v_keeper|, 1.2 m/s up.
  ++events_.parries;
  const float a = kPi + static_cast<float>(rng().Uniform(-60.0, 60.0)) * kDeg;
  const float out = 0.3f * speed + 2.5f * Len(kp.vx, kp.vy);
  ball_.x = std::min(ball_.x, kGoalLineX - 0.5f);
  ball_.vx = std::cos(a) * out;
  ball_.vy = std::sin(a) * out;
  ball_.vz = 1.2f;
  kp.no_claim = 0.5f;
  last_toucher_ = k;
  bound_for_goal_ = false;
}

// ---------------------------------------------------------------------------------------------
// Kicks (R6, R7).

void FootballEnv::Kick(int p, int button, int steps) {
  if (button == kShot) {
    Shoot(p, steps);
  } else {
    Pass(p, button, steps);
  }
  Player& pl = players_[p];
  owner_ = -1;
  last_toucher_ = p;
  pl.no_claim = 0.4f;  // R4: the kicker cannot re-claim his own kick at once
  pl.lockout = 0.35f;  // R5: the follow-through
}

void FootballEnv::Pass(int p, int button, int steps) {
  const Player& pl = players_[p];
  const float power = std::pow(Gauge(steps), button == kShortPass  ? 0.7f
                                             : button == kLongPass ? 0.65f
                                                                   : 0.55f);
  const float v = Len(pl.vx, pl.vy);
  const float px = pl.x + (v > 0.01f ? 0.2f * pl.vx / v : 0);
  const float py = pl.y + (v > 0.01f ? 0.2f * pl.vy / v : 0);
  const float ux = pl.direction ? kDirX[pl.direction] : pl.fx;
  const float uy = pl.direction ? kDirY[pl.direction] : pl.fy;
  // Section 6.1: the manual target M ahead along the stick, and each teammate's spot predicted
  // a moment ahead, scored by distance to M and angle off the stick.
  const float reach = Clamp(60.0f * power, 1.0f, 100.0f);
  const float mx = px + ux * reach, my = py + uy * reach;
  int receiver = -1;
  float best = 1e9f, tx = 0, ty = 0;
  for (int q = 0; q < n_players_; ++q) {
    const Player& o = players_[q];
    if (q == p || o.left != pl.left) continue;
    const float dq = Len(o.x - px, o.y - py);
    const float tau = 0.7f * std::pow(Clamp01(0.3f + 0.05f * dq), 0.7f);
    const float qx = o.x + o.vx * tau, qy = o.y + o.vy * tau;
    const float score = 0.8f * std::pow(Clamp01(Len(qx - mx, qy - my) / 70.0f), 0.8f) +
                        Angle(qx - px, qy - py, ux, uy) / kPi;
    if (score < best) {
      best = score;
      receiver = q;
      tx = qx;
      ty = qy;
    }
  }
  last_pass_receiver_ = receiver;
  ++events_.passes;
  // Power from the distance between p and the spot; the ball leaves from where it is.
  if (button == kLongPass) {  // a through ball: 20% of the distance further upfield
    tx += (pl.left ? 0.2f : -0.2f) * Len(tx - px, ty - py);
  }
  const float f = Clamp01(Len(tx - px, ty - py) / 60.0f);
  float dx = tx - ball_.x, dy = ty - ball_.y;
  float d = Len(dx, dy);
  if (d < 1e-3f) {
    dx = ux;
    dy = uy;
    d = 1;
  }
  float speed, lift;
  if (button == kHighPass) {
    speed = std::min(36.0f * (1.15f * std::pow(f, 1.4f) + 0.3f), 42.0f);
    lift = 0.45f - 0.15f * f;
  } else {
    speed = std::min(36.0f * (1.8f * std::pow(f, 1.4f) + 0.3f), 30.0f);
    lift = 0.11f;
  }
  // R6's noise: 2 degrees, up to 8 under pressure.
  const float a = static_cast<float>(rng().Normal()) * (2.0f + 6.0f * Pressure(p)) * kDeg;
  const float c = std::cos(a), s = std::sin(a);
  const float hx = (dx * c - dy * s) / d, hy = (dx * s + dy * c) / d;
  const float n = std::sqrt(1.0f + lift * lift);
  ball_.vx = hx / n * speed;
  ball_.vy = hy / n * speed;
  ball_.vz = lift / n * speed;
  shot_age_ = 1e9f;
}

void FootballEnv::Shoot(int p, int steps) {
  const Player& pl = players_[p];
  const float power_in = std::pow(Gauge(steps), 0.6f);
  const float gx = pl.left ? 55.0f : -55.0f;
  // Section 7.1: aim at the goal line, off centre by the stick's angle to the goal direction.
  const float sx = pl.x + 0.12f * pl.vx, sy = pl.y + 0.12f * pl.vy;
  float side = 0;
  if (pl.direction) {
    const float gdx = gx - sx, gdy = -sy;
    const float ux = kDirX[pl.direction], uy = kDirY[pl.direction];
    const float a = std::atan2(gdx * uy - gdy * ux, gdx * ux + gdy * uy);
    side = std::copysign(std::pow(std::min(std::abs(a) / (0.5f * kPi), 1.0f), 0.7f), a);
  }
  const float aim_x = gx, aim_y = side * 0.9f * kGoalHalfWidth;
  float ax = aim_x - ball_.x, ay = aim_y - ball_.y;
  const float ad = std::max(Len(ax, ay), 1e-3f);
  ax /= ad;
  ay /= ad;
  // Section 7.2: power from the gauge, the body's movement against the aim and its speed.
  const float v = Len(pl.vx, pl.vy);
  const float body = v > 0.5f ? Angle(pl.vx, pl.vy, ax, ay) : 0.0f;
  const float q = 1.0f - std::max(0.0f, body - 36.0f * kDeg) / kPi;
  const float f =
      Clamp01((0.7f + 0.3f * std::pow(q, 0.8f)) * (0.7f + 0.3f * std::pow(v / 8.0f, 0.3f)));
  const float power = std::min(45.0f * (0.7f + 0.3f * std::sqrt(power_in)) * f, 40.0f);
  // Section 7.3: difficulty from the body angle, speed away from dribbling pace, a bouncing or
  // fast-arriving ball (one-touch) and power above 30 m/s.
  const float velocity_ease = 1.0f - Clamp01(std::abs(v - 3.5f) / 4.0f);
  const float volley_ease = 1.0f - Clamp01((ball_.z - kBallRadius) / 1.0f);
  const float rel = Len(ball_.vx - pl.vx, ball_.vy - pl.vy);
  const float offset_ease = 1.0f - 0.5f * Clamp01((rel - 5.0f) / 20.0f);
  const float power_ease = 1.0f - Clamp01((power - 30.0f) / 20.0f);
  const float d = 1.0f - (0.4f + 0.6f * std::pow(q, 0.8f)) * (0.7f + 0.3f * velocity_ease) *
                             (0.3f + 0.7f * offset_ease) * (0.6f + 0.4f * volley_ease) *
                             (0.6f + 0.4f * power_ease);
  // The ideal shot is almost flat; the worst is lagged towards the body's movement, randomly
  // off in x and y, lifted and weaker; the shot lies between them, usually near the worst.
  const float in = std::sqrt(1.0f + 0.05f * 0.05f);
  const float ivx = ax / in * power, ivy = ay / in * power, ivz = 0.05f / in * power;
  float wx = ax, wy = ay;
  if (v > 0.5f) {
    wx += 0.8f * d * (pl.vx / v - ax);
    wy += 0.8f * d * (pl.vy / v - ay);
  }
  wx += static_cast<float>(rng().Uniform(-0.5, 0.5)) * d;
  wy += static_cast<float>(rng().Uniform(-0.5, 0.5)) * d;
  const float wz = 0.7f * std::pow(d, 0.7f);
  const float wn = std::max(std::sqrt(wx * wx + wy * wy + wz * wz), 1e-3f);
  const float wp = power * (1.0f - 0.5f * std::pow(d, 0.7f));
  const float w = static_cast<float>(std::pow(rng().Uniform(), 0.35));
  ball_.vx = ivx + w * (wx / wn * wp - ivx);
  ball_.vy = ivy + w * (wy / wn * wp - ivy);
  ball_.vz = ivz + w * (wz / wn * wp - ivz);
  shot_age_ = 0;
  ++events_.shots;
}

}  // namespace cadp::football
