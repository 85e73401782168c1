#include "core/algorithms/episode_replay.h"

namespace cadp {

ReplayMemoryTerms EstimateReplayTerms(const AgentConfig& agent, const LearnerConfig& learner,
                                      const EnvironmentSpec& spec) {
  ReplayMemoryTerms t;
  t.rows = static_cast<double>(learner.batch_size) * (spec.episode_limit + 1);
  const double h = agent.hidden_dim, e = agent.attention_embed_dim, heads = agent.attention_heads,
               n = spec.n_agents;
  t.agent_activations = 12 * h + heads * (3 * e + n) + 2 * (spec.obs_size + spec.n_actions + n);
  const double in = spec.obs_size + spec.n_actions + n;
  t.agent_parameters =
      in * h + 3 * 2 * h * h + h * (spec.n_actions + 1) + heads * 3 * h * e + heads * e * h;
  return t;
}

double EstimateMixer(const MixerConfig& mixer, const EnvironmentSpec& spec, bool parameters) {
  const MixerType* type = FindMixerType(mixer.name);
  const auto params = ResolveMixerParams(mixer);
  if (type == nullptr || !params.ok()) return 0.0;
  const auto& fn = parameters ? type->parameter_count : type->activations_per_row;
  return fn ? fn(*params, spec) : 0.0;
}

}  // namespace cadp
