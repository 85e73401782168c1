#include "core/envs/football/football_scripts.h"

#include <algorithm>
#include <cmath>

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

void PassThenShootActions(const FootballEnv& env, FootballScriptMemory& m,
                          absl::Span<int32_t> actions) {
  const int step = env.episode_step();
  if (step == 0) m = FootballScriptMemory();
  std::fill(actions.begin(), actions.end(), kIdle);
  if (env.n_agents() < 3) return;
  const Player& cb = env.players()[env.right_player(1)];
  const Player& carrier = env.players()[env.agent_player(0)];
  if (m.receiver < 0) {
    // Agent 2 starts on top (y < 0), agent 1 below; the pass goes to the one away from the CB.
    const int free = cb.y >= carrier.y ? 2 : 1;
    if (step >= 3) actions[free] = free == 2 ? kBottomRight : kTopRight;  // starts his run
    if (step == 3) actions[0] = free == 2 ? kTopRight : kBottomRight;
    if (step == 4) actions[0] = kShortPass;
    if (step == 5) m.receiver = free;
    return;
  }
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

}  // namespace cadp::football
