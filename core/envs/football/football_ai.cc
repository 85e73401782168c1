// The football rules' decisions, once per env step (football-sim.md R4's magnet, R8-R11): the
// right team's lagged perception, the loose ball's prediction and each player's intercept, the
// agents' desired velocity, the keepers, the pressing defenders, the recoverers and the left AI.
// Declared in football_env.h.
#include <algorithm>
#include <cmath>

#include "core/envs/football/football_env.h"
#include "core/envs/football/football_rules.h"

namespace cadp::football {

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
    SetWantMoving(pl, v.bx + 0.15f * v.bvx, v.by + 0.15f * v.bvy, v.bvx, v.bvy, pl.top_speed);
    return;
  }
  if (Len(cx - pl.x, cy - pl.y) < h) {
    // Hunting (section 9.1): the point of the carrier-goal line as far from the defender as
    // from the carrier, 0.8 m further goal-wards, 0.14 s of the carrier's run ahead.
    const float rx = pl.x - cx, ry = pl.y - cy, along = rx * ux + ry * uy;
    const float s = along > 0.1f ? std::min((rx * rx + ry * ry) / (2.0f * along), gd) : 0.0f;
    SetWantMoving(pl, cx + ux * (s + 0.8f) + 0.14f * cvx, cy + uy * (s + 0.8f) + 0.14f * cvy, cvx,
                  cvy, pl.top_speed);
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

}  // namespace cadp::football
