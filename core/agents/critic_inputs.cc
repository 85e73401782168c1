#include "core/agents/critic_inputs.h"

namespace cadp {

int CriticInputSize(CriticInput input, int n_agents, int obs_size, int state_size) {
  return state_size + (input == CriticInput::kAgentSpecific ? obs_size : 0) + n_agents;
}

template <typename T>
void BuildCriticInputs(CriticInput input, bool death_mask, const EpisodeBatch& batch,
                       nn::Matrix<T>* x) {
  const int B = batch.batch_size, slots = batch.max_t + 1, N = batch.n_agents;
  const int O = batch.obs_size, S = batch.state_size, A = batch.n_actions;
  const bool with_obs = input == CriticInput::kAgentSpecific;
  x->setZero(static_cast<nn::Index>(slots) * B * N, CriticInputSize(input, N, O, S));
  for (int t = 0; t < slots; ++t) {
    for (int b = 0; b < B; ++b) {
      const size_t bt = static_cast<size_t>(b) * slots + t;
      const float* state = batch.state.data() + bt * S;
      for (int i = 0; i < N; ++i) {
        const nn::Index row = (static_cast<nn::Index>(t) * B + b) * N + i;
        (*x)(row, S + (with_obs ? O : 0) + i) = T(1);
        if (death_mask && IsDeadAgent(batch.avail_actions.data() + (bt * N + i) * A, A)) continue;
        for (int f = 0; f < S; ++f) (*x)(row, f) = state[f];
        if (with_obs) {
          const float* obs = batch.obs.data() + (bt * N + i) * O;
          for (int f = 0; f < O; ++f) (*x)(row, S + f) = obs[f];
        }
      }
    }
  }
}

template void BuildCriticInputs(CriticInput, bool, const EpisodeBatch&, nn::Matrix<float>*);
template void BuildCriticInputs(CriticInput, bool, const EpisodeBatch&, nn::Matrix<double>*);

}  // namespace cadp
