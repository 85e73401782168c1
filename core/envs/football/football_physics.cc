// The football rules' physics, every 10 ms substep (football-sim.md R2-R4, R8, R9): player
// kinematics and separation, GRF's ball integrator, the lines, possession and claims, tackles
// and the keeper's saves. Declared in football_env.h.
#include <algorithm>
#include <cmath>

#include "core/envs/football/football_env.h"
#include "core/envs/football/football_rules.h"

namespace cadp::football {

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
  bool best_hands = false;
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
      best_hands = hands;
    }
  }
  if (best < 0) return;
  Player& pl = players_[best];
  const float rel = std::sqrt((ball_.vx - pl.vx) * (ball_.vx - pl.vx) +
                              (ball_.vy - pl.vy) * (ball_.vy - pl.vy) + ball_.vz * ball_.vz);
  const bool hands = best_hands;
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

}  // namespace cadp::football
