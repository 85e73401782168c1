// Shared constants and small helpers of the football rules (football_actions.cc, football_ai.cc,
// football_physics.cc): units, the stick vectors, geometry, GRF's gauge, mindset and hunting
// radius. Internal to core/envs/football/ (the rules' files include it; nothing else should).
#ifndef CADP_CORE_ENVS_FOOTBALL_FOOTBALL_RULES_H_
#define CADP_CORE_ENVS_FOOTBALL_FOOTBALL_RULES_H_

#include <algorithm>
#include <cmath>

#include "core/envs/football/football_env.h"

namespace cadp::football {

inline constexpr float kPi = 3.14159265358979f;
inline constexpr float kDeg = kPi / 180.0f;
inline constexpr float kWalk = 5.0f, kDribbleSpeed = 3.5f, kSprintSpeed = 8.0f;
inline constexpr float kSprintWithBall = 7.0f;  // section 2.1: x0.92 in ball-touch animations
inline constexpr float kPlayerRadius = 0.4f;
inline constexpr float kDiag = 0.70710678f;
// Unit stick vectors of actions 1..8 (left = -x, top = -y).
inline constexpr float kDirX[9] = {0, -1, -kDiag, 0, kDiag, 1, kDiag, 0, -kDiag};
inline constexpr float kDirY[9] = {0, 0, -kDiag, -1, -kDiag, 0, kDiag, 1, kDiag};
// The box (keeper hands): 16.5 m deep, |Y| <= 20.15.
inline constexpr float kBoxDepth = 16.5f, kBoxHalfWidth = 20.15f;

inline float Len(float x, float y) { return std::sqrt(x * x + y * y); }
inline float Clamp(float v, float lo, float hi) { return std::min(std::max(v, lo), hi); }
inline float Clamp01(float v) { return Clamp(v, 0.0f, 1.0f); }
// The unsigned angle between two non-zero vectors.
inline float Angle(float ax, float ay, float bx, float by) {
  return std::abs(std::atan2(ax * by - ay * bx, ax * bx + ay * by));
}

// Section 5: the power gauge after `steps` held steps of 100 ms.
inline float Gauge(int steps) { return Clamp01((100.0f * steps - 60.0f) / 940.0f); }

// Section 9.3: the role's mindset (laziness and hunting radius).
inline float Mindset(Role r) {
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
inline float HuntRadius(float mindset, float avg_speed) {
  return (10.0f + 10.0f * (1.0f - mindset)) * (0.5f + 0.5f * (1.0f - avg_speed / 8.0f)) * 0.72f;
}

inline bool InBox(float x, float y, bool right_goal) {
  return (right_goal ? x >= 55.0f - kBoxDepth : x <= -55.0f + kBoxDepth) &&
         std::abs(y) <= kBoxHalfWidth;
}

inline void SetWant(Player& pl, float tx, float ty, float max_speed) {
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

// SetWant for a target moving at (tvx, tvy): its velocity plus the arrival term, capped
// [DES]. The plain arrival rule trails a target moving at v by v / 2.6 (1.9 m at walking
// pace), which let a walking carrier keep a hunting defender at 3-4 m forever.
inline void SetWantMoving(Player& pl, float tx, float ty, float tvx, float tvy, float max_speed) {
  float wx = tvx + 2.6f * (tx - pl.x), wy = tvy + 2.6f * (ty - pl.y);
  const float w = Len(wx, wy);
  if (w > max_speed) {
    wx *= max_speed / w;
    wy *= max_speed / w;
  }
  pl.want_vx = wx;
  pl.want_vy = wy;
}

}  // namespace cadp::football

#endif  // CADP_CORE_ENVS_FOOTBALL_FOOTBALL_RULES_H_
