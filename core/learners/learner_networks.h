// LearnerNetworks: what every value-based learner (QLearner, MaxQLearner, QtranLearner) keeps
// around its loss, as a base class: its online networks with their hard-updated target copies,
// the optimizer over all online parameters, the step count, the metrics it declares and the
// agent network that acts. Also the checks of LearnerConfig's shared fields and the optimizer
// they name.
//
// Checkpoint entries: "learner.<name>.<parameter>" for an online network and
// "learner.target_<name>.<parameter>" for its target (QLearner's names since before this base:
// learner.agent, learner.target_agent, learner.mixer, learner.target_mixer), the optimizer under
// "learner.optimizer", the step count as "learner.train_steps". The optimizer's list and
// parameters() name each parameter "<network>.<parameter>" (agent.fc1.weight), as the PyTorch
// oracle does.
//
// Not thread-safe; a learner owns its networks. Snapshot() returns an immutable Policy that any
// thread may use.
//
// Example (in a learner's Create):
//   l->InitNetworks(l->agent_.get(),
//                   {{"agent", l->agent_->NamedParameters(),
//                     l->target_agent_->NamedParameters()}},
//                   learner_config, MetricsOf(kMetricKeys));
//   ... ComputeGradients(batch) ...
//   stats.grad_norm = l->StepOptimizer();  // clip, step, count
#ifndef CADP_CORE_LEARNERS_LEARNER_NETWORKS_H_
#define CADP_CORE_LEARNERS_LEARNER_NETWORKS_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/agents/agent_network.h"
#include "core/agents/policy.h"
#include "core/learners/learner_config.h"
#include "core/learners/learner_metric.h"
#include "core/nn/optim.h"
#include "core/nn/parameter.h"
#include "core/nn/serialize.h"

namespace cadp {

// INVALID_ARGUMENT (naming the field) for lr, gamma, td_lambda, grad_norm_clip, threads or the
// optimizer out of range: the fields every value-based learner reads.
absl::Status ValidateLearnerConfig(const LearnerConfig& config);

// Adam (PyTorch's betas and eps) or RMSprop (optim_alpha, optim_eps) with config.lr over params.
template <typename T>
std::unique_ptr<nn::Optimizer<T>> MakeOptimizer(const LearnerConfig& config,
                                                const nn::ParameterList<T>& params);

// An online network and its target copy (empty when the learner keeps none).
template <typename T>
struct TrainedNetwork {
  std::string name;  // "agent": entries learner.agent.* and learner.target_agent.*
  nn::ParameterList<T> online;
  nn::ParameterList<T> target;
};

template <typename T>
class LearnerNetworks {
 public:
  LearnerNetworks(const LearnerNetworks&) = delete;
  LearnerNetworks& operator=(const LearnerNetworks&) = delete;

  // The scalars the learner's Train reports, in order.
  const std::vector<LearnerMetric>& metrics() const { return metrics_; }
  // Every network's online parameters, named "<network>.<parameter>" (the optimizer's list).
  const nn::ParameterList<T>& parameters() const { return params_; }
  // The target copies' parameters, named as in parameters() (networks without one left out); for
  // tests that give the targets weights of their own.
  nn::ParameterList<T> target_parameters();
  int64_t train_steps() const { return train_steps_; }

  // target := online for every network with a target.
  void UpdateTargets();
  // A fresh immutable copy of the acting agent's weights.
  std::shared_ptr<const Policy> Snapshot() const;

  // The networks (online and target), the optimizer's state and the step count.
  void Save(nn::TensorArchive* archive) const;
  // Restores what Save wrote; the next step is then bit-identical to the saved learner's.
  // NOT_FOUND / INVALID_ARGUMENT for a missing or mis-shaped entry (the learner may then be
  // partly restored: discard it).
  absl::Status Load(const nn::TensorArchive& archive);

 protected:
  LearnerNetworks() = default;
  ~LearnerNetworks() = default;

  // Sets the networks (in the optimizer's order), the acting agent (one of them, owned by the
  // learner), the optimizer config names and the metrics, then copies the targets.
  void InitNetworks(AgentNetwork<T>* acting, std::vector<TrainedNetwork<T>> networks,
                    const LearnerConfig& config, std::vector<LearnerMetric> metrics);
  // After the loss's gradients: clips their global norm to config.grad_norm_clip, steps the
  // optimizer and counts the step. Returns the norm before clipping.
  double StepOptimizer();

  std::vector<TrainedNetwork<T>> networks_;
  nn::ParameterList<T> params_;
  int64_t train_steps_ = 0;

 private:
  AgentNetwork<T>* acting_ = nullptr;
  double grad_norm_clip_ = 0;
  std::unique_ptr<nn::Optimizer<T>> optimizer_;
  std::vector<LearnerMetric> metrics_;
};

extern template class LearnerNetworks<float>;
extern template class LearnerNetworks<double>;

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_LEARNER_NETWORKS_H_
