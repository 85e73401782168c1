#include "core/learners/q_learner.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "core/learners/pruning_loss.h"
#include "core/nn/ops.h"
#include "core/util/logging.h"
#include "core/util/parallel.h"
#include "core/util/status_macros.h"

namespace cadp {
using nn::Index;

template <typename T>
absl::StatusOr<std::unique_ptr<BasicQLearner<T>>> BasicQLearner<T>::Create(
    const AgentConfig& agent, const MixerConfig& mixer, const LearnerConfig& learner,
    const PruningConfig& pruning, const EnvironmentSpec& spec, uint64_t seed) {
  RETURN_IF_ERROR(ValidateAgentConfig(agent, spec.n_agents, spec.n_actions, spec.obs_size));
  RETURN_IF_ERROR(ValidateMixerConfig(mixer, spec));
  RETURN_IF_ERROR(ValidateLearnerConfig(learner));
  if (pruning.normalization != PruningNormalization::kMeanEntries &&
      pruning.normalization != PruningNormalization::kSumAgents) {
    return absl::InvalidArgumentError("pruning.normalization: unknown normalization");
  }
  std::unique_ptr<BasicQLearner> l(new BasicQLearner());
  l->agent_config_ = agent;
  l->mixer_config_ = mixer;
  // The checkpoint entries keep the names of the Run's fixed window of before (old checkpoints
  // restore their half-logged windows).
  std::vector<LearnerMetric> metrics = {{"td_loss", "window.td_loss"}};
  if (agent.kind == AgentKind::kCadp) metrics.push_back({"pruning_loss", "window.pruning_loss"});
  metrics.push_back({"grad_norm", "window.grad_norm"});
  metrics.push_back({"q_taken_mean", "window.q_taken"});
  metrics.push_back({"target_mean", "window.target"});
  if (agent.kind == AgentKind::kCadp) metrics.push_back({"self_confidence", "window.self_conf"});
  l->config_ = learner;
  l->pruning_ = pruning;
  l->spec_ = spec;
  Rng rng(seed);
  l->agent_ =
      std::make_unique<AgentNetwork<T>>(agent, spec.n_agents, spec.n_actions, spec.obs_size, &rng);
  ASSIGN_OR_RETURN(l->mixer_, MakeMixer<T>(mixer, spec, &rng));
  Rng target_rng(seed + 1);  // overwritten by UpdateTargets below
  l->target_agent_ = std::make_unique<AgentNetwork<T>>(agent, spec.n_agents, spec.n_actions,
                                                       spec.obs_size, &target_rng);
  ASSIGN_OR_RETURN(l->target_mixer_, MakeMixer<T>(mixer, spec, &target_rng));
  std::vector<TrainedNetwork<T>> networks = {
      {"agent", l->agent_->NamedParameters(), l->target_agent_->NamedParameters()}};
  if (l->mixer_) {
    networks.push_back(
        {"mixer", l->mixer_->NamedParameters(), l->target_mixer_->NamedParameters()});
  }
  l->InitNetworks(l->agent_.get(), std::move(networks), learner, std::move(metrics));
  const int shards = std::min(std::max(learner.threads, 1), learner.batch_size);
  if (shards > 1) {
    LearnerConfig one = learner;
    one.threads = 1;
    for (int s = 1; s < shards; ++s) {
      ASSIGN_OR_RETURN(auto replica, Create(agent, mixer, one, pruning, spec, seed));
      l->replicas_.push_back(std::move(replica));
    }
    l->shard_batches_.resize(shards);
  }
  l->UpdateTargets();
  return l;
}

template <typename T>
void BasicQLearner<T>::UpdateTargets() {
  LearnerNetworks<T>::UpdateTargets();
  for (auto& r : replicas_) CopyTargetsTo(*r);
}

template <typename T>
void BasicQLearner<T>::CopyTargetsTo(BasicQLearner& replica) const {
  for (size_t k = 0; k < networks_.size(); ++k) {
    CADP_CHECK(nn::CopyParameterValues(networks_[k].target, replica.networks_[k].target).ok());
  }
}

template <typename T>
absl::Status BasicQLearner<T>::Load(const nn::TensorArchive& archive) {
  RETURN_IF_ERROR(LearnerNetworks<T>::Load(archive));
  for (auto& r : replicas_) CopyTargetsTo(*r);  // online weights are copied at every step
  return absl::OkStatus();
}

template <typename T>
void BasicQLearner<T>::PrepareBatch(const EpisodeBatch& batch) {
  data_.Fill(agent_->layout(), agent_config_, spec_, batch);
}

template <typename T>
void BasicQLearner<T>::ComputeTargets(const EpisodeBatch& batch) {
  const int B = batch.batch_size, Tm = batch.max_t, N = spec_.n_agents;
  const Index TB = static_cast<Index>(Tm) * B, BN = static_cast<Index>(B) * N;
  target_tape_.Reset();
  target_tape_.set_grad_enabled(false);
  auto tout = UnrollAgent(*target_agent_, target_tape_, data_, ExecutionMode::kCentralized, &h0_);
  const nn::Matrix<T>& tq = tout.q.value();
  // Next actions from slots 1..T: the online argmax (double Q) or the target's own.
  if (!config_.double_q) GreedyActions(tq, data_.avail, BN, TB * N, &next_actions_);
  GatherChosen(tq, BN, next_actions_, TB, N, &target_agent_qs_);
  // Q_tot^- per transition (or per agent for IQL).
  if (mixer_) {
    target_tot_ =
        MixChosen(*target_mixer_, target_tape_, target_tape_.InputRef(&target_agent_qs_),
                  &data_.states_next, next_actions_, tq, data_.avail, BN, &target_mix_scratch_)
            .q_tot.value();
  } else {
    target_tot_ = target_agent_qs_;
  }
  // Targets y [TB, C] with C = 1 (mixer) or N (IQL).
  TdTargets(data_, target_tot_, config_.gamma, config_.td_lambda, &y_);
}

template <typename T>
LearnerStats BasicQLearner<T>::ComputeGradients(const EpisodeBatch& batch, double pruning_weight) {
  if (replicas_.empty()) return ComputeShard(batch, pruning_weight, nullptr);
  return ComputeSharded(batch, pruning_weight);
}

namespace {

// Valid transitions of episodes [b0, b1): filled and no terminal step before (the TD mask).
int64_t ValidTransitions(const EpisodeBatch& batch, int b0, int b1) {
  int64_t valid = 0;
  for (int b = b0; b < b1; ++b) {
    for (int t = 0; t < batch.max_t; ++t) {
      const size_t bt = static_cast<size_t>(b) * batch.max_t + t;
      if (batch.filled[bt]) ++valid;
      if (batch.terminated[bt]) break;
    }
  }
  return valid;
}

// Episodes [b0, b1) of `batch` into *out (same max_t; the layouts are episode-major, so each
// buffer is one contiguous range).
void CopyEpisodes(const EpisodeBatch& batch, int b0, int b1, EpisodeBatch* out) {
  out->batch_size = b1 - b0;
  out->max_t = batch.max_t;
  out->n_agents = batch.n_agents;
  out->obs_size = batch.obs_size;
  out->state_size = batch.state_size;
  out->n_actions = batch.n_actions;
  auto range = [&](const auto& from, auto& to) {
    const size_t per = from.size() / static_cast<size_t>(batch.batch_size);
    to.assign(from.begin() + static_cast<ptrdiff_t>(per * b0),
              from.begin() + static_cast<ptrdiff_t>(per * b1));
  };
  range(batch.obs, out->obs);
  range(batch.state, out->state);
  range(batch.avail_actions, out->avail_actions);
  range(batch.actions, out->actions);
  range(batch.reward, out->reward);
  range(batch.terminated, out->terminated);
  range(batch.filled, out->filled);
}

}  // namespace

template <typename T>
LearnerStats BasicQLearner<T>::ComputeSharded(const EpisodeBatch& batch, double pruning_weight) {
  const int shards = static_cast<int>(replicas_.size()) + 1;
  const int B = batch.batch_size;
  CADP_CHECK(B > 0) << "QLearner: empty batch";
  // Contiguous, near-equal groups of episodes (fewer shards than requested for a small batch).
  const int used = std::min(shards, B);
  std::vector<int> first(used + 1);
  for (int s = 0; s <= used; ++s) first[s] = static_cast<int>(static_cast<int64_t>(B) * s / used);
  const int64_t valid = ValidTransitions(batch, 0, B);
  std::vector<ShardWeights> weights(used);
  for (int s = 0; s < used; ++s) {
    CopyEpisodes(batch, first[s], first[s + 1], &shard_batches_[s]);
    weights[s].transitions =
        valid > 0 ? static_cast<double>(ValidTransitions(batch, first[s], first[s + 1])) / valid
                  : 0.0;
    weights[s].episodes = static_cast<double>(first[s + 1] - first[s]) / B;
  }
  for (int s = 1; s < used; ++s) {
    CADP_CHECK(nn::CopyParameterValues(params_, replicas_[s - 1]->params_).ok());
  }
  std::vector<LearnerStats> part(used);
  ParallelShards(used, [&](int s) {
    BasicQLearner& shard = s == 0 ? *this : *replicas_[s - 1];
    part[s] = shard.ComputeShard(shard_batches_[s], pruning_weight, &weights[s]);
  });
  // The gradients of the weighted shard losses add up to the batch loss's, in shard order.
  for (int s = 1; s < used; ++s) {
    const nn::ParameterList<T>& from = replicas_[s - 1]->params_;
    for (size_t p = 0; p < params_.size(); ++p) params_[p].param->grad += from[p].param->grad;
  }
  LearnerStats stats;
  stats.self_confidence = 0;
  for (int s = 0; s < used; ++s) {
    const double w = weights[s].transitions;
    stats.td_loss += w * part[s].td_loss;
    stats.pruning_loss += w * part[s].pruning_loss;
    if (s == 0) {
      for (const auto& [name, value] : part[s].mixer_losses) stats.mixer_losses.push_back({name, 0});
    }
    for (size_t k = 0; k < stats.mixer_losses.size(); ++k) {
      stats.mixer_losses[k].second += weights[s].episodes * part[s].mixer_losses[k].second;
    }
    stats.td_error_abs += w * part[s].td_error_abs;
    stats.q_taken_mean += w * part[s].q_taken_mean;
    stats.target_mean += w * part[s].target_mean;
    stats.self_confidence += w * part[s].self_confidence;
  }
  if (valid == 0) stats.self_confidence = 1.0;
  double mixer_loss = 0;
  for (const auto& [name, value] : stats.mixer_losses) mixer_loss += value;
  stats.loss = stats.td_loss + mixer_loss +
               (agent_config_.kind == AgentKind::kCadp ? pruning_weight * stats.pruning_loss : 0.0);
  stats.grad_norm = nn::GlobalGradNorm(params_);
  stats.train_steps = train_steps_;
  return stats;
}

template <typename T>
LearnerStats BasicQLearner<T>::ComputeShard(const EpisodeBatch& batch, double pruning_weight,
                                            const ShardWeights* weights) {
  PrepareBatch(batch);
  const int B = batch.batch_size, Tm = batch.max_t, N = spec_.n_agents;
  const Index TB = static_cast<Index>(Tm) * B, BN = static_cast<Index>(B) * N;
  // Online pass first: double Q reads its argmax at t+1.
  tape_.Reset();
  tape_.set_grad_enabled(true);
  auto out = UnrollAgent(*agent_, tape_, data_, ExecutionMode::kCentralized, &h0_);
  const nn::Matrix<T>& q = out.q.value();
  if (config_.double_q) GreedyActions(q, data_.avail, BN, TB * N, &next_actions_);
  ComputeTargets(batch);

  const MixerOutput<T> mixed = MixTaken(out.q, TB);
  const nn::Var<T> q_tot = mixed.q_tot;
  const nn::Matrix<T>* td_mask = &data_.mask;
  if (!mixer_) {
    mask_agents_ = data_.mask.replicate(1, N);
    td_mask = &mask_agents_;
  }
  nn::Var<T> td = nn::Sub(q_tot, tape_.InputRef(&y_));
  nn::Var<T> td_loss = nn::MaskedMean(nn::Square(td), *td_mask);
  // A shard's terms carry its share of the batch's means (ComputeSharded).
  auto weighted = [&](nn::Var<T> term, double w) {
    return weights == nullptr ? term : nn::Scale(term, static_cast<T>(w));
  };
  nn::Var<T> loss = weighted(td_loss, weights ? weights->transitions : 1.0);
  // The mixer's terms are means over episodes (QPLEX's over its rows), so a shard's share is its
  // episodes'.
  for (const MixerLoss<T>& term : mixed.losses) {
    loss = nn::Add(loss, weighted(term.value, weights ? weights->episodes : 1.0));
  }

  LearnerStats stats;
  stats.self_confidence = 1.0;
  if (out.confidence.valid()) {
    const PruningTerm<T> term =
        PruningLoss(out.confidence, TB, agent_config_.attention_heads, static_cast<int>(N),
                    data_.mask, pruning_.normalization, &diag_idx_);
    nn::Var<T> pruning = term.loss;
    stats.pruning_loss = static_cast<double>(pruning.value()(0, 0));
    stats.self_confidence = term.self_confidence;
    if (pruning_weight != 0.0) {
      const double w = pruning_weight * (weights ? weights->transitions : 1.0);
      loss = nn::Add(loss, nn::Scale(pruning, static_cast<T>(w)));
    }
  }
  nn::ZeroGrad(params_);
  tape_.Backward(loss);
  stats.grad_norm = nn::GlobalGradNorm(params_);
  stats.loss = static_cast<double>(loss.value()(0, 0));  // weighted in a shard; recomputed there
  stats.td_loss = static_cast<double>(td_loss.value()(0, 0));
  for (const MixerLoss<T>& term : mixed.losses) {
    stats.mixer_losses.push_back({term.name, static_cast<double>(term.value.value()(0, 0))});
  }
  const nn::Matrix<T>& qt = q_tot.value();
  double valid = 0, q_sum = 0, y_sum = 0, abs_sum = 0;
  for (Index r = 0; r < TB; ++r) {
    for (Index c = 0; c < qt.cols(); ++c) {
      if ((*td_mask)(r, c) == T(0)) continue;
      valid += 1;
      q_sum += static_cast<double>(qt(r, c));
      y_sum += static_cast<double>(y_(r, c));
      abs_sum += std::abs(static_cast<double>(qt(r, c) - y_(r, c)));
    }
  }
  if (valid > 0) {
    stats.q_taken_mean = q_sum / valid;
    stats.target_mean = y_sum / valid;
    stats.td_error_abs = abs_sum / valid;
  }
  stats.train_steps = train_steps_;
  return stats;
}

template <typename T>
MixerOutput<T> BasicQLearner<T>::MixTaken(nn::Var<T> q_all, Index transitions) {
  nn::Var<T> taken = ChosenQValues(q_all, 0, data_.actions, transitions, spec_.n_agents);
  if (!mixer_) return {taken, {}};
  return MixChosen(*mixer_, tape_, taken, &data_.states_cur, data_.actions, q_all.value(),
                   data_.avail, 0, &mix_scratch_);
}

template <typename T>
std::vector<double> BasicQLearner<T>::MixedQValues(const EpisodeBatch& batch) {
  PrepareBatch(batch);
  const int B = batch.batch_size, Tm = batch.max_t;
  const Index TB = static_cast<Index>(Tm) * B;
  tape_.Reset();
  tape_.set_grad_enabled(false);
  auto out = UnrollAgent(*agent_, tape_, data_, ExecutionMode::kCentralized, &h0_);
  const nn::Matrix<T>& q_tot = MixTaken(out.q, TB).q_tot.value();
  const nn::Matrix<T> tot = mixer_ ? q_tot : nn::Matrix<T>(q_tot.rowwise().sum());
  tape_.set_grad_enabled(true);
  return EpisodeMajor(tot, B, Tm);
}

template <typename T>
LearnerStats BasicQLearner<T>::Train(const EpisodeBatch& batch, double pruning_weight) {
  LearnerStats stats = ComputeGradients(batch, pruning_weight);
  stats.grad_norm = this->StepOptimizer();
  stats.train_steps = train_steps_;
  const std::pair<const char*, double> values[] = {
      {"td_loss", stats.td_loss},           {"pruning_loss", stats.pruning_loss},
      {"grad_norm", stats.grad_norm},       {"q_taken_mean", stats.q_taken_mean},
      {"target_mean", stats.target_mean},   {"self_confidence", stats.self_confidence}};
  for (const LearnerMetric& m : this->metrics()) {
    for (const auto& [key, value] : values) {
      if (m.key == key) stats.metrics.push_back({m.key, value});
    }
  }
  return stats;
}

template class BasicQLearner<float>;
template class BasicQLearner<double>;

}  // namespace cadp
