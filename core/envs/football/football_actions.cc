// The football rules' actions and kicks (football-sim.md R5-R7): the 19 actions with sticky
// semantics, the desired speeds, GRF's auto passes and shots. Declared in football_env.h.
#include <algorithm>
#include <cmath>

#include "core/envs/football/football_env.h"
#include "core/envs/football/football_rules.h"

namespace cadp::football {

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
