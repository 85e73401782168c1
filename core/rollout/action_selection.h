// Action selection over available actions, as strategies (PyMARL's action selectors):
//   - epsilon-greedy (EpsilonGreedyActionSelector): with probability epsilon a uniformly random
//     available action, else the available action with the highest output (the first on ties);
//   - greedy: that action, drawing nothing;
//   - sampling (SoftPoliciesSelector / EPyMARL's multinomial): an action drawn from the softmax
//     of the outputs over the available actions. For a policy that outputs logits this is its
//     policy; for Q-values it is Boltzmann exploration at temperature 1.
// The runner and the PolicyService both act with these, so acting through the server and
// training choose actions the same way. Probabilities() gives the distribution Select draws
// from (the Act reply's action_probs).
#ifndef CADP_CORE_ROLLOUT_ACTION_SELECTION_H_
#define CADP_CORE_ROLLOUT_ACTION_SELECTION_H_

#include <cmath>
#include <cstdint>

#include "core/util/rng.h"

namespace cadp {

// The available action with the highest output, the first on ties.
inline int32_t GreedyAction(const float* outputs, const uint8_t* mask, int n_actions) {
  int32_t choice = -1;
  for (int j = 0; j < n_actions; ++j) {
    if (mask[j] != 0 && (choice < 0 || outputs[j] > outputs[choice])) choice = j;
  }
  return choice;
}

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
  return GreedyAction(q, mask, n_actions);
}

enum class ActionSelection { kEpsilonGreedy, kGreedy, kSample };

struct ActionSelector {
  ActionSelection kind = ActionSelection::kEpsilonGreedy;
  double epsilon = 0;  // kEpsilonGreedy only, in [0, 1]

  static ActionSelector EpsilonGreedy(double epsilon) {
    return {ActionSelection::kEpsilonGreedy, epsilon};
  }
  static ActionSelector Greedy() { return {ActionSelection::kGreedy, 0}; }
  static ActionSelector Sample() { return {ActionSelection::kSample, 0}; }

  // Whether Select draws from its stream (greedy never does).
  bool draws() const { return kind != ActionSelection::kGreedy; }

  // One agent's action from its outputs (n_actions values or logits) and mask (at least one
  // available). Epsilon-greedy draws as SelectAction; sampling draws one uniform number.
  int32_t Select(const float* outputs, const uint8_t* mask, int n_actions, Rng& rng) const {
    switch (kind) {
      case ActionSelection::kEpsilonGreedy:
        return SelectAction(outputs, mask, n_actions, epsilon, rng);
      case ActionSelection::kGreedy:
        return GreedyAction(outputs, mask, n_actions);
      case ActionSelection::kSample: {
        const double max = outputs[GreedyAction(outputs, mask, n_actions)];
        double total = 0;
        for (int j = 0; j < n_actions; ++j) total += mask[j] != 0 ? std::exp(outputs[j] - max) : 0;
        double u = rng.Uniform() * total;
        int32_t last = -1;
        for (int j = 0; j < n_actions; ++j) {
          if (mask[j] == 0) continue;
          last = j;
          u -= std::exp(outputs[j] - max);
          if (u < 0) return j;
        }
        return last;  // rounding left u at 0: the last available action
      }
    }
    return GreedyAction(outputs, mask, n_actions);
  }

  // The distribution Select draws from, into probs[n_actions] (0 for unavailable actions).
  void Probabilities(const float* outputs, const uint8_t* mask, int n_actions,
                     float* probs) const {
    const int32_t greedy = GreedyAction(outputs, mask, n_actions);
    int available = 0;
    for (int j = 0; j < n_actions; ++j) available += mask[j] != 0;
    double total = 0;
    if (kind == ActionSelection::kSample) {
      for (int j = 0; j < n_actions; ++j) {
        total += mask[j] != 0 ? std::exp(outputs[j] - outputs[greedy]) : 0;
      }
    }
    for (int j = 0; j < n_actions; ++j) {
      double p = 0;
      if (mask[j] != 0) {
        switch (kind) {
          case ActionSelection::kEpsilonGreedy:
            p = epsilon / available + (j == greedy ? 1 - epsilon : 0);
            break;
          case ActionSelection::kGreedy:
            p = j == greedy ? 1 : 0;
            break;
          case ActionSelection::kSample:
            p = std::exp(outputs[j] - outputs[greedy]) / total;
            break;
        }
      }
      probs[j] = static_cast<float>(p);
    }
  }
};

}  // namespace cadp

#endif  // CADP_CORE_ROLLOUT_ACTION_SELECTION_H_
