// The centralized critic's inputs for policy-gradient backbones (issue 13's MAPPO;
// ../shared/reference/baselines-vd-pg.md 1.2): one row per (slot, episode, agent), the
// agent-specific value input that marlbenchmark/on-policy's paper recommends, built from what every
// SMAC-layout environment gives (obs_i, state, avail_i):
//   kStateId       EP_ID: [state, onehot(i)]
//   kAgentSpecific AS:    [state, obs_i, onehot(i)]   (the default)
// With death masking (on-policy's use_mustalive), the row of an agent that is dead at that slot
// (only its no-op available, SMAC's rule) is zeros except its ID one-hot: the paper's "zero state
// plus agent ID" for dead agents.
//
// Example:
//   nn::MatrixF x;
//   BuildCriticInputs(CriticInput::kAgentSpecific, /*death_mask=*/true, batch, &x);
//   // x: [(T+1)*B*N, CriticInputSize(...)], row (t*B + b)*N + i (time-major, as the agents')
#ifndef CADP_CORE_AGENTS_CRITIC_INPUTS_H_
#define CADP_CORE_AGENTS_CRITIC_INPUTS_H_

#include "core/envs/episode_batch.h"
#include "core/nn/tensor.h"

namespace cadp {

enum class CriticInput { kStateId, kAgentSpecific };

int CriticInputSize(CriticInput input, int n_agents, int obs_size, int state_size);

template <typename T>
void BuildCriticInputs(CriticInput input, bool death_mask, const EpisodeBatch& batch,
                       nn::Matrix<T>* x);

// One step of E environments (the on-policy rollout's): obs [E*N*O], state [E*S], avail
// [E*N*A] -> out [E*N rows of CriticInputSize], row e*N + i.
void BuildCriticStepInputs(CriticInput input, bool death_mask, int n_agents, int obs_size,
                           int state_size, int n_actions, const float* obs, const float* state,
                           const uint8_t* avail, int envs, float* out);

}  // namespace cadp

#endif  // CADP_CORE_AGENTS_CRITIC_INPUTS_H_
