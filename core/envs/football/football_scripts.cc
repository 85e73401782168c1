#include "core/envs/football/football_scripts.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

namespace cadp::football {

void RunAndShootActions(const FootballEnv& env, absl::Span<int32_t> actions) {
  const int step = env.episode_step();
  for (int i = 0; i < env.n_agents(); ++i) {
    const int p = env.agent_player(i);
    const Player& pl = env.players()[p];
    if (step == 0) {
      actions[i] = kRight;
    } else if (step == 1) {
      actions[i] = kSprint;
    } else if (env.owner() == p && std::hypot(55.0f - pl.x, pl.y) < 12.0f) {
      actions[i] = kShot;
    } else {
      actions[i] = kRight;
    }
  }
}

namespace {

// The stick direction (action 1..8) closest to (dx, dy); y points down (bottom = +y).
int StickTowards(float dx, float dy) {
  static constexpr int kByOctant[8] = {kRight, kBottomRight, kBottom, kBottomLeft,
                                       kLeft,  kTopLeft,     kTop,    kTopRight};
  const int k = static_cast<int>(std::lround(std::atan2(dy, dx) / (0.25 * M_PI)));
  return kByOctant[(k % 8 + 8) % 8];
}

// T5 and T6's opening (steps 0-4): the carrier waits for the centre-back to commit, turns and
// short-passes to the agent on the side away from him, who starts his diagonal run at step 3.
// True while the opening runs (actions set); afterwards memory.receiver names the receiver.
bool OpeningPass(const FootballEnv& env, FootballScriptMemory& m, absl::Span<int32_t> actions) {
  const int step = env.episode_step();
  if (step == 0) m = FootballScriptMemory();
  std::fill(actions.begin(), actions.end(), kIdle);
  if (m.receiver >= 0) return false;
  const Player& cb = env.players()[env.right_player(1)];
  const Player& carrier = env.players()[env.agent_player(0)];
  // Agent 2 starts on top (y < 0), agent 1 below; the pass goes to the one away from the CB.
  const int free = cb.y >= carrier.y ? 2 : 1;
  if (step >= 3) actions[free] = free == 2 ? kBottomRight : kTopRight;  // starts his run
  if (step == 3) actions[0] = free == 2 ? kTopRight : kBottomRight;
  if (step == 4) actions[0] = kShortPass;
  if (step == 5) m.receiver = free;
  return true;
}

}  // namespace

void PassThenShootActions(const FootballEnv& env, FootballScriptMemory& m,
                          absl::Span<int32_t> actions) {
  if (OpeningPass(env, m, actions)) return;
  const int p = env.agent_player(m.receiver);
  const Player& r = env.players()[p];
  actions[3 - m.receiver] = kRight;
  if (env.owner() == p) ++m.carried;
  const bool top = r.y < 0;
  if (m.shoot_at < 0 && m.carried > 0 && (std::hypot(55.0f - r.x, r.y) < 14.0f || m.carried >= 6)) {
    m.shoot_at = m.carried;
  }
  if (m.carried == 0) {
    actions[m.receiver] = top ? kBottomRight : kTopRight;  // the magnet brings him onto the ball
  } else if (m.shoot_at < 0) {
    actions[m.receiver] = r.y < -2 ? kBottomRight : r.y > 2 ? kTopRight : kRight;
  } else if (m.carried == m.shoot_at) {
    actions[m.receiver] = top ? kBottom : kTop;  // the stick towards the far post
  } else if (m.carried == m.shoot_at + 1) {
    actions[m.receiver] = kShot;
  }
}

void PassAndSquareActions(const FootballEnv& env, FootballScriptMemory& m,
                          absl::Span<int32_t> actions) {
  if (OpeningPass(env, m, actions)) return;
  const int r = m.receiver, o = 3 - r;  // the receiver and the third agent
  const Player& rp = env.players()[env.agent_player(r)];
  const Player& op = env.players()[env.agent_player(o)];
  const Player& keeper = env.players()[env.right_player(0)];
  // The third agent makes for the far side of the goal, 9 m out, and waits there.
  const float tx = 46.0f, ty = rp.y < 0 ? 4.0f : -4.0f;
  if (std::hypot(tx - op.x, ty - op.y) > 1.0f) actions[o] = StickTowards(tx - op.x, ty - op.y);
  switch (m.phase) {
    case 0:
      if (env.owner() == env.agent_player(r)) ++m.carried;
      if (m.carried == 0) {
        actions[r] = rp.y < 0 ? kBottomRight : kTopRight;  // the magnet brings him onto the ball
      } else if (std::hypot(keeper.x - rp.x, keeper.y - rp.y) < 6.0f || m.carried >= 12) {
        actions[r] = StickTowards(op.x - rp.x, op.y - rp.y);  // the keeper is drawn: aim across
        m.phase = 1;
      } else {
        actions[r] = StickTowards(50.0f - rp.x, -rp.y);
      }
      break;
    case 1:
      actions[r] = kShortPass;
      m.phase = 2;
      break;
    case 2:
      if (env.owner() != env.agent_player(r)) {  // the pass is away: a first-time shot
        actions[o] = kShot;
        m.phase = 3;
      }
      break;
    default:
      if (env.owner() == env.agent_player(o)) actions[o] = kShot;
      break;
  }
}

}  // namespace cadp::football
