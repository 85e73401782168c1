// The combat environment: movement, pathing and separation. Declared in combat_env.h; the shared
// constants and helpers are in combat_internal.h.
#include "core/envs/combat/combat_env.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/envs/combat/combat_internal.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp::combat {

const PathingGrid* CombatEnv::GridFor(const Unit& u) const {
  if (u.stats->air) return nullptr;
  return u.stats->cliff_walker ? &scenario_.cliff : &scenario_.ground;
}

bool CombatEnv::PathableFor(int index, float x, float y) const {
  if (x < 0 || y < 0 || x >= kMapSize || y >= kMapSize) return false;
  const PathingGrid* g = GridFor(units_[index]);
  return g == nullptr || g->PathableAt(x, y);
}

bool CombatEnv::LineClear(const PathingGrid& g, float x0, float y0, float x1, float y1) const {
  const float d = Dist(x0, y0, x1, y1);
  const int n = static_cast<int>(d / 0.5f) + 1;
  for (int i = 1; i <= n; ++i) {
    const float t = static_cast<float>(i) / n;
    if (!g.PathableAt(x0 + t * (x1 - x0), y0 + t * (y1 - y0))) return false;
  }
  return true;
}

const CombatEnv::FlowField& CombatEnv::Field(int grid, int goal_cell) const {
  ++field_clock_;
  FlowField* slot = &fields_[0];
  for (FlowField& f : fields_) {
    if (f.grid == grid && f.goal == goal_cell) {
      f.last_used = field_clock_;
      return f;
    }
    if (f.last_used < slot->last_used) slot = &f;
  }
  // Breadth-first search from the goal over 8-connected pathable cells (no corner cutting).
  const PathingGrid& g = grid == 0 ? scenario_.ground : scenario_.cliff;
  slot->grid = grid;
  slot->goal = goal_cell;
  slot->last_used = field_clock_;
  std::fill(slot->dist.begin(), slot->dist.end(), kUnreached);
  uint16_t queue[kMapSize * kMapSize];
  int head = 0, tail = 0;
  slot->dist[goal_cell] = 0;
  queue[tail++] = static_cast<uint16_t>(goal_cell);
  while (head < tail) {
    const int c = queue[head++];
    const int cx = c % kMapSize, cy = c / kMapSize;
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0) continue;
        const int nx = cx + dx, ny = cy + dy;
        if (!g.Pathable(nx, ny)) continue;
        if (dx != 0 && dy != 0 && (!g.Pathable(cx + dx, cy) || !g.Pathable(cx, cy + dy))) continue;
        const int n = ny * kMapSize + nx;
        if (slot->dist[n] != kUnreached) continue;
        slot->dist[n] = static_cast<uint16_t>(slot->dist[c] + 1);
        queue[tail++] = static_cast<uint16_t>(n);
      }
    }
  }
  return *slot;
}

void CombatEnv::TryMove(Unit& u, float dx, float dy, const PathingGrid* g) {
  const float hi = kMapSize - 1e-3f;
  const float nx = std::clamp(u.x + dx, 0.0f, hi), ny = std::clamp(u.y + dy, 0.0f, hi);
  if (g == nullptr || g->PathableAt(nx, ny)) {
    u.x = nx;
    u.y = ny;
  } else if (g->PathableAt(nx, u.y)) {  // slide along the wall
    u.x = nx;
  } else if (g->PathableAt(u.x, ny)) {
    u.y = ny;
  }
}

void CombatEnv::MoveToward(int index, float gx, float gy, float max_dist) {
  Unit& u = units_[index];
  if (max_dist <= 0) return;
  float dx = gx - u.x, dy = gy - u.y;
  const float d = Len(dx, dy);
  if (d < 1e-6f) return;
  const float step = std::min(max_dist, d);
  const PathingGrid* g = GridFor(u);
  bool clear = g == nullptr || g->convex;
  if (!clear) {
    // Whether the straight line is walkable, cached per (unit cell, goal cell) and judged between
    // the cells' centres.
    const int from = static_cast<int>(u.y) * kMapSize + static_cast<int>(u.x);
    const int to = std::clamp(static_cast<int>(gy), 0, kMapSize - 1) * kMapSize +
                   std::clamp(static_cast<int>(gx), 0, kMapSize - 1);
    if (from != u.los_from || to != u.los_to) {
      u.los_from = from;
      u.los_to = to;
      u.los_clear = LineClear(*g, from % kMapSize + 0.5f, from / kMapSize + 0.5f,
                              to % kMapSize + 0.5f, to / kMapSize + 0.5f);
    }
    clear = u.los_clear;
  }
  if (!clear) {
    // Walk the breadth-first flow field toward the goal cell: aim at the best neighbour's centre.
    const int goal = std::clamp(static_cast<int>(gy), 0, kMapSize - 1) * kMapSize +
                     std::clamp(static_cast<int>(gx), 0, kMapSize - 1);
    const FlowField& f = Field(g == &scenario_.ground ? 0 : 1, goal);
    const int cx = static_cast<int>(u.x), cy = static_cast<int>(u.y);
    const uint16_t here = f.dist[cy * kMapSize + cx];
    if (here != kUnreached && here > 0) {
      int best = -1;
      uint16_t best_d = here;
      for (int oy = -1; oy <= 1; ++oy) {
        for (int ox = -1; ox <= 1; ++ox) {
          const int nx = cx + ox, ny = cy + oy;
          if ((ox == 0 && oy == 0) || nx < 0 || ny < 0 || nx >= kMapSize || ny >= kMapSize) {
            continue;
          }
          const uint16_t nd = f.dist[ny * kMapSize + nx];
          if (nd < best_d) best_d = nd, best = ny * kMapSize + nx;
        }
      }
      if (best >= 0) {
        dx = best % kMapSize + 0.5f - u.x;
        dy = best / kMapSize + 0.5f - u.y;
        const float n = Len(dx, dy);
        if (n > 1e-6f) {
          TryMove(u, dx / n * step, dy / n * step, g);
          return;
        }
      }
    }
  }
  TryMove(u, dx / d * step, dy / d * step, g);
}

namespace {

// Moves a body by (dx, dy) if it stays on its pathable cells (sliding along walls); false when
// blocked.
bool Nudge(CombatEnv::Body& b, float dx, float dy) {
  auto ok = [&](float x, float y) {
    if (x < 0 || y < 0 || x >= kMapSize || y >= kMapSize) return false;
    return b.grid == nullptr || b.grid->PathableAt(x, y);
  };
  if (ok(b.x + dx, b.y + dy)) {
    b.x += dx;
    b.y += dy;
  } else if (dx != 0 && ok(b.x + dx, b.y)) {
    b.x += dx;
  } else if (dy != 0 && ok(b.x, b.y + dy)) {
    b.y += dy;
  } else {
    return false;
  }
  return true;
}

}  // namespace

void CombatEnv::ResolveOverlaps(int passes) {
  // SC2 separation: overlapping units of one layer (ground, colossi, air) come apart. Friends push
  // friends, half the overlap each, except that a unit standing to attack holds its ground and
  // the other yields; enemies never push each other: they block, so of two enemies the one that
  // walked in since the last pass is moved back. Static structures never move. Sweep and prune
  // along x over a compact copy of the living units.
  int n = 0;
  float max_radius = 0;
  for (int i = 0; i < n_units_; ++i) {
    const Unit& u = units_[i];
    if (!u.alive) continue;
    const UnitStats& st = *u.stats;
    bodies_[n++] = Body{u.x,
                        u.y,
                        st.radius,
                        static_cast<uint8_t>(st.air ? 2 : (st.cliff_walker ? 1 : 0)),
                        st.speed > 0,
                        u.ally,
                        u.holding,
                        u.moved,
                        static_cast<int16_t>(i),
                        GridFor(u)};
    max_radius = std::max(max_radius, st.radius);
  }
  for (int pass = 0; pass < passes; ++pass) {
    for (int a = 1; a < n; ++a) {  // insertion sort by x: nearly sorted between passes
      const Body v = bodies_[a];
      int b = a - 1;
      while (b >= 0 && bodies_[b].x > v.x) {
        bodies_[b + 1] = bodies_[b];
        --b;
      }
      bodies_[b + 1] = v;
    }
    float worst = 0;  // largest overlap this pass, relative to the radii sum
    for (int p = 0; p < n; ++p) {
      Body& a = bodies_[p];
      const float reach = a.r + max_radius;
      for (int q = p + 1; q < n; ++q) {
        Body& b = bodies_[q];
        float dx = b.x - a.x;
        if (dx >= reach) break;
        const float rr = a.r + b.r;
        float dy = b.y - a.y;
        if (std::fabs(dx) >= rr || std::fabs(dy) >= rr || a.layer != b.layer) continue;
        const float d2 = dx * dx + dy * dy;
        if (d2 >= rr * rr * 0.9801f) continue;  // less than 1% overlap: touching is fine
        const float dist = std::sqrt(d2);
        const float overlap = rr - dist;
        float d = dist;
        if (d < 1e-5f) {  // coincident: separate along a direction fixed by the pair
          const int lo = std::min(a.index, b.index), hi = std::max(a.index, b.index);
          const float angle = 2.399963f * static_cast<float>(lo * 31 + hi);
          const float sign = a.index < b.index ? 1.0f : -1.0f;
          dx = sign * std::cos(angle);
          dy = sign * std::sin(angle);
          d = 1;
        }
        // Who yields: among friends the one that is not holding, among enemies the one that moved;
        // both when the rule cannot tell them apart, and both in the second half of a step's
        // passes, where what is left is a jam (a unit held between a holder and an enemy) that
        // SC2's pathing would never have let form.
        const bool friends = a.ally == b.ally;
        bool ya = friends ? !a.holding : a.moved, yb = friends ? !b.holding : b.moved;
        if (ya == yb || (2 * pass >= passes && passes > 1)) ya = yb = true;
        const float wa = a.movable && ya ? 1.0f : 0.0f, wb = b.movable && yb ? 1.0f : 0.0f;
        if (wa + wb == 0) continue;
        const float ux = dx / d, uy = dy / d;
        // Each moves its share, sliding along walls; a share that a wall (or immobility) stops
        // goes to the other unit.
        const float sa = overlap * wa / (wa + wb), sb = overlap * wb / (wa + wb);
        const bool a_moved = a.movable && Nudge(a, -ux * sa, -uy * sa);
        const bool b_moved = b.movable && Nudge(b, ux * sb, uy * sb);
        if (!a_moved && b.movable) Nudge(b, ux * sa, uy * sa);
        if (!b_moved && a.movable) Nudge(a, -ux * sb, -uy * sb);
        worst = std::max(worst, overlap / rr);
      }
    }
    if (worst < 0.04f) break;  // what is left is a fraction of that: units only touch
  }
  for (int p = 0; p < n; ++p) {
    Unit& u = units_[bodies_[p].index];
    u.x = bodies_[p].x;
    u.y = bodies_[p].y;
  }
}

}  // namespace cadp::combat
