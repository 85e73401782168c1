// EpisodeBatch: a batch of B recorded episodes in PyMARL's padded layout, the learner's input.
//
// Time runs over T+1 "slots": slot t holds what the agents saw before acting at step t
// (observations, state, avail_actions) and, for t < T, what they did and got (actions, reward,
// terminated, filled). Slot T holds the observation after the last transition, so targets can
// bootstrap from it. Episodes shorter than T are padded with zeros and filled = 0.
//
// Layouts (row-major, env-major then time): obs [B, T+1, N, O], state [B, T+1, S],
// avail_actions [B, T+1, N, A] (0/1), actions [B, T, N], reward [B, T], terminated [B, T]
// (1 where the transition ended the episode without bootstrapping: win, loss, or a time limit
// without continuing_episode), filled [B, T] (1 for real transitions, 0 for padding).
// An agent is dead at slot t when only its no-op is available (SMAC's rule).
//
// It lives with the environments (what they produced, laid out for learning) so that agents and
// learners can both read it without depending on each other.
//
// A value type; not thread-safe. The replay buffer (core/runtime) produces batches truncated to
// their longest episode.
#ifndef CADP_CORE_ENVS_EPISODE_BATCH_H_
#define CADP_CORE_ENVS_EPISODE_BATCH_H_

#include <cstddef>
#include <cstdint>
#include <vector>

namespace cadp {

// SMAC's rule for one agent's avail_actions row: dead when only its no-op (action 0) is available.
inline bool IsDeadAgent(const uint8_t* avail, int n_actions) {
  if (avail[0] == 0) return false;
  for (int a = 1; a < n_actions; ++a) {
    if (avail[a] != 0) return false;
  }
  return true;
}

struct EpisodeBatch {
  int batch_size = 0;  // B
  int max_t = 0;       // T: transitions per episode (slots are T + 1)
  int n_agents = 0;    // N
  int obs_size = 0;    // O
  int state_size = 0;  // S
  int n_actions = 0;   // A

  std::vector<float> obs;              // [B, T+1, N, O]
  std::vector<float> state;            // [B, T+1, S]
  std::vector<uint8_t> avail_actions;  // [B, T+1, N, A]
  std::vector<int32_t> actions;        // [B, T, N]
  std::vector<float> reward;           // [B, T]
  std::vector<uint8_t> terminated;     // [B, T]
  std::vector<uint8_t> filled;         // [B, T]

  // Sizes the buffers for the current fields (contents unspecified).
  void Resize() {
    const size_t b = batch_size, t = max_t, n = n_agents;
    obs.resize(b * (t + 1) * n * obs_size);
    state.resize(b * (t + 1) * state_size);
    avail_actions.resize(b * (t + 1) * n * n_actions);
    actions.resize(b * t * n);
    reward.resize(b * t);
    terminated.resize(b * t);
    filled.resize(b * t);
  }
};

}  // namespace cadp

#endif  // CADP_CORE_ENVS_EPISODE_BATCH_H_
