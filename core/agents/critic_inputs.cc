#include "core/agents/critic_inputs.h"

#include <algorithm>

namespace cadp {

int CriticInputSize(CriticInput input, int n_agents, int obs_size, int state_size) {
  return state_size + (input == CriticInput::kAgentSpecific ? obs_size : 0) + n_agents;
}

namespace {

// One agent's row: [state | obs_i (AS) | onehot(i)], or the id alone when death-masked and dead.
template <typename T>
void CriticRow(CriticInput input, bool death_mask, int i, int N, int O, int S, int A,
               const float* obs_i, const float* state, const uint8_t* avail_i, T* row) {
  const bool with_obs = input == CriticInput::kAgentSpecific;
  std::fill(row, row + CriticInputSize(input, N, O, S), T(0));
  row[S + (with_obs ? O : 0) + i] = T(1);
  if (death_mask && IsDeadAgent(avail_i, A)) return;
  for (int f = 0; f < S; ++f) row[f] = state[f];
  if (with_obs) {
    for (int f = 0; f < O; ++f) row[S + f] = obs_i[f];
  }
}

}  // namespace

void BuildCriticStepInputs(CriticInput input, bool death_mask, int N, int O, int S, int A,
                           const float* obs, const float* state, const uint8_t* avail, int envs,
                           float* out) {
  const int width = CriticInputSize(input, N, O, S);
  for (int e = 0; e < envs; ++e) {
    for (int i = 0; i < N; ++i) {
      const size_t r = static_cast<size_t>(e) * N + i;
      CriticRow(input, death_mask, i, N, O, S, A, obs + r * O, state + static_cast<size_t>(e) * S,
                avail + r * A, out + r * width);
    }
  }
}

template <typename T>
void BuildCriticInputs(CriticInput input, bool death_mask, const EpisodeBatch& batch,
                       nn::Matrix<T>* x) {
  const int B = batch.batch_size, slots = batch.max_t + 1, N = batch.n_agents;
  const int O = batch.obs_size, S = batch.state_size, A = batch.n_actions;
  x->setZero(static_cast<nn::Index>(slots) * B * N, CriticInputSize(input, N, O, S));
  for (int t = 0; t < slots; ++t) {
    for (int b = 0; b < B; ++b) {
      const size_t bt = static_cast<size_t>(b) * slots + t;
      for (int i = 0; i < N; ++i) {
        const nn::Index row = (static_cast<nn::Index>(t) * B + b) * N + i;
        CriticRow(input, death_mask, i, N, O, S, A, batch.obs.data() + (bt * N + i) * O,
                  batch.state.data() + bt * S, batch.avail_actions.data() + (bt * N + i) * A,
                  x->data() + row * x->cols());
      }
    }
  }
}

template void BuildCriticInputs(CriticInput, bool, const EpisodeBatch&, nn::Matrix<float>*);
template void BuildCriticInputs(CriticInput, bool, const EpisodeBatch&, nn::Matrix<double>*);

}  // namespace cadp
