// QTRAN-base ("qtran_learner") as an Algorithm: core/learners' QtranLearner inside EpisodeReplay
// (episode_replay.h), PyMARL's run.py. Preset qtran (core/runtime/presets.cc).
#include <memory>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/algorithms/algorithm.h"
#include "core/algorithms/episode_replay.h"
#include "core/learners/qtran_learner.h"
#include "core/mixers/qtran.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

absl::Status ValidateQtran(const AlgorithmSetup& s) {
  // The joint network is QTRAN's own (learner.qtran.*); a mixer named here would be ignored.
  if (s.mixer.name != "none") {
    return absl::InvalidArgumentError(absl::StrCat(
        "mixer.name: the qtran_learner has its own joint network (learner.qtran.*) and reads no "
        "mixer; set mixer.name=none, not '",
        s.mixer.name, "'"));
  }
  return QtranLearner::Validate(s.agent, s.learner, s.spec);
}

absl::StatusOr<std::unique_ptr<Algorithm>> CreateQtran(const AlgorithmSetup& s) {
  ASSIGN_OR_RETURN(auto learner, QtranLearner::Create(s.agent, s.learner, s.spec, s.seed));
  return std::unique_ptr<Algorithm>(new EpisodeReplay<QtranLearner>(s, std::move(learner)));
}

AlgorithmMemory EstimateQtranMemory(const AlgorithmSetup& s) {
  AlgorithmMemory m;
  const EnvironmentSpec& spec = s.spec;
  m.data_bytes = ReplayBuffer::Bytes(s.learner.buffer_size, spec);
  const ReplayMemoryTerms t = EstimateReplayTerms(s.agent, s.learner, spec);
  // Per (episode, step) row, three passes of the joint network (taken, greedy, target): the
  // encodings of N agents (three layers of H + A) and Q's and V's hidden layers.
  const QtranConfig& q = s.learner.qtran;
  const double layers = q.network_size == QtranNetworkSize::kBig ? 3 : 2;
  const double per_step =
      3 * (3 * spec.n_agents * (s.agent.hidden_dim + spec.n_actions) + 2 * layers * q.embed_dim);
  m.batch_bytes = static_cast<int64_t>(
      t.rows * (2 * spec.n_agents * t.agent_activations + per_step) * sizeof(float));
  // Weights, gradients, two optimizer moments, the target copy and the acting snapshot.
  const double joint = QtranJointNetwork<float>::ParameterCount(
      q.embed_dim, q.network_size == QtranNetworkSize::kBig, s.agent.hidden_dim, spec);
  m.parameter_bytes = static_cast<int64_t>(6 * (t.agent_parameters + joint) * sizeof(float));
  return m;
}

}  // namespace

CADP_REGISTER_ALGORITHM(qtran_learner,
                        AlgorithmType{.name = "qtran_learner",
                                      .description = "QTRAN-base: a joint Q_jt and V_jt that "
                                                     "the per-agent utilities are made to "
                                                     "factorize, from episode replay",
                                      .validate = ValidateQtran,
                                      .create = CreateQtran,
                                      .estimate_memory = EstimateQtranMemory})

}  // namespace cadp
