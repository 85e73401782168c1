// The Q-learner family ("q_learner": IQL, VDN, QMIX and QPLEX, with or without CADP) as an
// Algorithm: core/learners' QLearner inside EpisodeReplay (episode_replay.h: PyMARL's run.py,
// epsilon-greedy episodes into a replay buffer, one learner step per iteration once it holds a
// batch, target updates every learner.target_update_interval_episodes episodes).
#include <memory>
#include <utility>

#include "core/algorithms/algorithm.h"
#include "core/algorithms/episode_replay.h"
#include "core/learners/q_learner.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

absl::StatusOr<std::unique_ptr<Algorithm>> CreateQLearning(const AlgorithmSetup& setup) {
  ASSIGN_OR_RETURN(auto learner, QLearner::Create(setup.agent, setup.mixer, setup.learner,
                                                  setup.pruning, setup.spec, setup.seed));
  return std::unique_ptr<Algorithm>(new EpisodeReplay<QLearner>(setup, std::move(learner)));
}

AlgorithmMemory EstimateQLearningMemory(const AlgorithmSetup& s) {
  AlgorithmMemory m;
  const EnvironmentSpec& spec = s.spec;
  m.data_bytes = ReplayBuffer::Bytes(s.learner.buffer_size, spec);
  // The learner's tape over a sampled batch, for the online and the target networks: the agent's
  // activations per (episode, step, agent) row and the mixer's per (episode, step) row.
  const ReplayMemoryTerms t = EstimateReplayTerms(s.agent, s.learner, spec);
  const double per_step = EstimateMixer(s.mixer, spec, /*parameters=*/false);
  m.batch_bytes = static_cast<int64_t>(
      2 * t.rows * (spec.n_agents * t.agent_activations + per_step) * sizeof(float));
  // Weights, gradients, two Adam moments, the target copy and the acting snapshot: six copies.
  const double mixer_count = EstimateMixer(s.mixer, spec, /*parameters=*/true);
  m.parameter_bytes = static_cast<int64_t>(6 * (t.agent_parameters + mixer_count) * sizeof(float));
  return m;
}

}  // namespace

CADP_REGISTER_ALGORITHM(q_learner,
                        AlgorithmType{.name = "q_learner",
                                      .description = "value-decomposition Q-learning (IQL, VDN, "
                                                     "QMIX, QPLEX) from episode replay, with "
                                                     "CADP's pruning loss for CADP agents",
                                      .create = CreateQLearning,
                                      .estimate_memory = EstimateQLearningMemory})

}  // namespace cadp
