// Epsilon-greedy action selection over available actions (PyMARL's EpsilonGreedyActionSelector):
// with probability epsilon a uniformly random available action, else the available action with
// the highest Q-value (the first on ties). The runner and the PolicyService both act with it, so
// acting through the server and training choose actions the same way.
#ifndef CADP_CORE_ROLLOUT_ACTION_SELECTION_H_
#define CADP_CORE_ROLLOUT_ACTION_SELECTION_H_

#include <cstdint>

#include "core/util/rng.h"

namespace cadp {

// q and mask are one agent's rows of n_actions; at least one action must be available. Draws one
// uniform number from rng (and one more for a random action), so the stream advances the same
// way whatever the Q-values.
inline int32_t SelectAction(const float* q, const uint8_t* mask, int n_actions, double epsilon,
                            Rng& rng) {
  int32_t choice = -1;
  if (rng.Uniform() < epsilon) {
    int count = 0;
    for (int j = 0; j < n_actions; ++j) count += mask[j] != 0;
    int pick = static_cast<int>(rng.UniformInt(count));
    for (int j = 0; j < n_actions && choice < 0; ++j) {
      if (mask[j] != 0 && pick-- == 0) choice = j;
    }
    return choice;
  }
  for (int j = 0; j < n_actions; ++j) {
    if (mask[j] != 0 && (choice < 0 || q[j] > q[choice])) choice = j;
  }
  return choice;
}

}  // namespace cadp

#endif  // CADP_CORE_ROLLOUT_ACTION_SELECTION_H_
