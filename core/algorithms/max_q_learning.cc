// Weighted QMIX ("max_q_learner": OW-QMIX and CW-QMIX, learner.wqmix.weighting) as an Algorithm:
// core/learners' MaxQLearner inside EpisodeReplay (episode_replay.h), PyMARL's run.py as
// oxwhirl/wqmix runs it. Presets ow_qmix and cw_qmix (core/runtime/presets.cc).
#include <memory>
#include <utility>

#include "core/algorithms/algorithm.h"
#include "core/algorithms/episode_replay.h"
#include "core/learners/max_q_learner.h"
#include "core/mixers/feedforward.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

absl::Status ValidateMaxQ(const AlgorithmSetup& s) {
  return MaxQLearner::Validate(s.agent, s.mixer, s.learner, s.spec);
}

absl::StatusOr<std::unique_ptr<Algorithm>> CreateMaxQ(const AlgorithmSetup& s) {
  ASSIGN_OR_RETURN(auto learner, MaxQLearner::Create(s.agent, s.mixer, s.learner, s.spec, s.seed));
  return std::unique_ptr<Algorithm>(new EpisodeReplay<MaxQLearner>(s, std::move(learner)));
}

AlgorithmMemory EstimateMaxQMemory(const AlgorithmSetup& s) {
  AlgorithmMemory m;
  const EnvironmentSpec& spec = s.spec;
  m.data_bytes = ReplayBuffer::Bytes(s.learner.buffer_size, spec);
  AgentConfig central = s.agent;
  central.hidden_dim = s.learner.wqmix.central_hidden_dim;
  const ReplayMemoryTerms t = EstimateReplayTerms(s.agent, s.learner, spec);
  const ReplayMemoryTerms c = EstimateReplayTerms(central, s.learner, spec);
  // The tape: the QMIX agent, the central agent and its target per (episode, step, agent) row;
  // per (episode, step) row the QMIX mixer and three passes of the feed-forward mixer (online,
  // target at u-hat_{t+1} and, for CW, at u-hat_t), each about five layers of its width.
  const double E = s.learner.wqmix.central_embed_dim;
  const double per_step = EstimateMixer(s.mixer, spec, /*parameters=*/false) + 3 * 5 * E;
  m.batch_bytes = static_cast<int64_t>(
      t.rows * (spec.n_agents * (t.agent_activations + 2 * c.agent_activations) + per_step) *
      sizeof(float));
  // Weights, gradients, two optimizer moments and a fifth copy: the acting snapshot for the QMIX
  // networks, the target for the central ones.
  const double qmix = t.agent_parameters + EstimateMixer(s.mixer, spec, /*parameters=*/true);
  const double star = c.agent_parameters + FeedForwardMixer<float>::ParameterCount(
                                               s.learner.wqmix.central_embed_dim, spec);
  m.parameter_bytes = static_cast<int64_t>(5 * (qmix + star) * sizeof(float));
  return m;
}

}  // namespace

CADP_REGISTER_ALGORITHM(max_q_learner,
                        AlgorithmType{.name = "max_q_learner",
                                      .description = "Weighted QMIX (OW-QMIX, CW-QMIX): QMIX "
                                                     "weighted towards an unrestricted central "
                                                     "Q-hat*, from episode replay",
                                      .validate = ValidateMaxQ,
                                      .create = CreateMaxQ,
                                      .estimate_memory = EstimateMaxQMemory})

}  // namespace cadp
