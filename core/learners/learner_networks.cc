#include "core/learners/learner_networks.h"

#include <utility>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {

absl::Status ValidateLearnerConfig(const LearnerConfig& learner) {
  if (!(learner.lr > 0) || !(learner.gamma >= 0 && learner.gamma <= 1)) {
    return absl::InvalidArgumentError("learner: lr must be positive and gamma in [0, 1]");
  }
  if (!(learner.td_lambda >= 0 && learner.td_lambda <= 1)) {
    return absl::InvalidArgumentError("learner.td_lambda must be in [0, 1]");
  }
  if (!(learner.grad_norm_clip > 0)) {
    return absl::InvalidArgumentError("learner.grad_norm_clip must be positive");
  }
  if (learner.threads < 0) return absl::InvalidArgumentError("learner.threads must be >= 0");
  if (learner.optimizer != OptimizerKind::kAdam && learner.optimizer != OptimizerKind::kRmsProp) {
    return absl::InvalidArgumentError("learner.optimizer: unknown optimizer");
  }
  return absl::OkStatus();
}

template <typename T>
std::unique_ptr<nn::Optimizer<T>> MakeOptimizer(const LearnerConfig& config,
                                                const nn::ParameterList<T>& params) {
  if (config.optimizer == OptimizerKind::kAdam) {
    nn::AdamOptions o;
    o.lr = config.lr;
    return std::make_unique<nn::Adam<T>>(params, o);
  }
  nn::RmsPropOptions o;
  o.lr = config.lr;
  o.alpha = config.optim_alpha;
  o.eps = config.optim_eps;
  return std::make_unique<nn::RmsProp<T>>(params, o);
}

namespace {

template <typename T>
void AppendPrefixed(const std::string& prefix, const nn::ParameterList<T>& from,
                    nn::ParameterList<T>* out) {
  for (const nn::NamedParameter<T>& p : from) {
    out->push_back({nn::JoinName(prefix, p.name), p.param});
  }
}

}  // namespace

template <typename T>
void LearnerNetworks<T>::InitNetworks(AgentNetwork<T>* acting,
                                      std::vector<TrainedNetwork<T>> networks,
                                      const LearnerConfig& config,
                                      std::vector<LearnerMetric> metrics) {
  acting_ = acting;
  networks_ = std::move(networks);
  params_.clear();
  for (const TrainedNetwork<T>& n : networks_) AppendPrefixed(n.name, n.online, &params_);
  grad_norm_clip_ = config.grad_norm_clip;
  optimizer_ = MakeOptimizer(config, params_);
  metrics_ = std::move(metrics);
  UpdateTargets();
}

template <typename T>
nn::ParameterList<T> LearnerNetworks<T>::target_parameters() {
  nn::ParameterList<T> out;
  for (const TrainedNetwork<T>& n : networks_) AppendPrefixed(n.name, n.target, &out);
  return out;
}

template <typename T>
void LearnerNetworks<T>::UpdateTargets() {
  for (const TrainedNetwork<T>& n : networks_) {
    if (!n.target.empty()) CADP_CHECK(nn::CopyParameterValues(n.online, n.target).ok());
  }
}

template <typename T>
std::shared_ptr<const Policy> LearnerNetworks<T>::Snapshot() const {
  return Policy::FromNetwork(*acting_);
}

template <typename T>
double LearnerNetworks<T>::StepOptimizer() {
  const double norm = nn::ClipGradNorm(params_, grad_norm_clip_);
  optimizer_->Step();
  ++train_steps_;
  return norm;
}

template <typename T>
void LearnerNetworks<T>::Save(nn::TensorArchive* archive) const {
  for (const TrainedNetwork<T>& n : networks_) {
    nn::SaveParameters(n.online, absl::StrCat("learner.", n.name), archive);
    if (!n.target.empty()) {
      nn::SaveParameters(n.target, absl::StrCat("learner.target_", n.name), archive);
    }
  }
  optimizer_->SaveState("learner.optimizer", archive);
  archive->PutInt("learner.train_steps", train_steps_);
}

template <typename T>
absl::Status LearnerNetworks<T>::Load(const nn::TensorArchive& archive) {
  ASSIGN_OR_RETURN(const int64_t steps, archive.GetInt("learner.train_steps"));
  for (const TrainedNetwork<T>& n : networks_) {
    RETURN_IF_ERROR(nn::LoadParameters(archive, absl::StrCat("learner.", n.name), n.online));
    if (!n.target.empty()) {
      RETURN_IF_ERROR(
          nn::LoadParameters(archive, absl::StrCat("learner.target_", n.name), n.target));
    }
  }
  RETURN_IF_ERROR(optimizer_->LoadState(archive, "learner.optimizer"));
  train_steps_ = steps;
  return absl::OkStatus();
}

template std::unique_ptr<nn::Optimizer<float>> MakeOptimizer(const LearnerConfig&,
                                                             const nn::ParameterList<float>&);
template std::unique_ptr<nn::Optimizer<double>> MakeOptimizer(const LearnerConfig&,
                                                              const nn::ParameterList<double>&);
template class LearnerNetworks<float>;
template class LearnerNetworks<double>;

}  // namespace cadp
