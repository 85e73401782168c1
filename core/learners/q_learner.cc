#include "core/learners/q_learner.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "core/nn/ops.h"
#include "core/util/logging.h"
#include "core/util/parallel.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

using nn::Index;

// Index of the first maximal available action of row r of q (avail 0/1 in the same shape).
template <typename T>
int ArgmaxAvail(const nn::Matrix<T>& q, const nn::Matrix<T>& avail, Index r) {
  int best = -1;
  T best_v = -std::numeric_limits<T>::infinity();
  for (Index a = 0; a < q.cols(); ++a) {
    if (avail(r, a) == T(0)) continue;
    if (best < 0 || q(r, a) > best_v) {
      best = static_cast<int>(a);
      best_v = q(r, a);
    }
  }
  return best < 0 ? 0 : best;  // a row with nothing available (padding) takes action 0
}

}  // namespace

template <typename T>
absl::StatusOr<std::unique_ptr<BasicQLearner<T>>> BasicQLearner<T>::Create(
    const AgentConfig& agent, const MixerConfig& mixer, const LearnerConfig& learner,
    const PruningConfig& pruning, const EnvironmentSpec& spec, uint64_t seed) {
  RETURN_IF_ERROR(ValidateAgentConfig(agent, spec.n_agents, spec.n_actions, spec.obs_size));
  RETURN_IF_ERROR(ValidateMixerConfig(mixer, spec));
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
  if (pruning.normalization != PruningNormalization::kMeanEntries &&
      pruning.normalization != PruningNormalization::kSumAgents) {
    return absl::InvalidArgumentError("pruning.normalization: unknown normalization");
  }
  std::unique_ptr<BasicQLearner> l(new BasicQLearner());
  l->agent_config_ = agent;
  l->mixer_config_ = mixer;
  // The checkpoint entries keep the names of the Run's fixed window of before (old checkpoints
  // restore their half-logged windows).
  l->metrics_ = {{"td_loss", "window.td_loss"}};
  if (agent.kind == AgentKind::kCadp) l->metrics_.push_back({"pruning_loss", "window.pruning_loss"});
  l->metrics_.push_back({"grad_norm", "window.grad_norm"});
  l->metrics_.push_back({"q_taken_mean", "window.q_taken"});
  l->metrics_.push_back({"target_mean", "window.target"});
  if (agent.kind == AgentKind::kCadp) {
    l->metrics_.push_back({"self_confidence", "window.self_conf"});
  }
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
  l->agent_params_ = l->agent_->NamedParameters();
  l->target_agent_params_ = l->target_agent_->NamedParameters();
  if (l->mixer_) {
    l->mixer_params_ = l->mixer_->NamedParameters();
    l->target_mixer_params_ = l->target_mixer_->NamedParameters();
  }
  for (const auto& p : l->agent_->NamedParameters("agent")) l->params_.push_back(p);
  if (l->mixer_) {
    for (const auto& p : l->mixer_->NamedParameters("mixer")) l->params_.push_back(p);
  }
  if (learner.optimizer == OptimizerKind::kAdam) {
    nn::AdamOptions o;
    o.lr = learner.lr;
    l->optimizer_ = std::make_unique<nn::Adam<T>>(l->params_, o);
  } else {
    nn::RmsPropOptions o;
    o.lr = learner.lr;
    o.alpha = learner.optim_alpha;
    o.eps = learner.optim_eps;
    l->optimizer_ = std::make_unique<nn::RmsProp<T>>(l->params_, o);
  }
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
nn::ParameterList<T> BasicQLearner<T>::target_parameters() {
  nn::ParameterList<T> out = target_agent_->NamedParameters("agent");
  if (target_mixer_) {
    for (const auto& p : target_mixer_->NamedParameters("mixer")) out.push_back(p);
  }
  return out;
}

template <typename T>
void BasicQLearner<T>::UpdateTargets() {
  CADP_CHECK(nn::CopyParameterValues(agent_params_, target_agent_params_).ok());
  if (mixer_) CADP_CHECK(nn::CopyParameterValues(mixer_params_, target_mixer_params_).ok());
  for (auto& r : replicas_) {
    CADP_CHECK(nn::CopyParameterValues(target_agent_params_, r->target_agent_params_).ok());
    if (mixer_) {
      CADP_CHECK(nn::CopyParameterValues(target_mixer_params_, r->target_mixer_params_).ok());
    }
  }
}

template <typename T>
std::shared_ptr<const Policy> BasicQLearner<T>::Snapshot() const {
  auto policy = Policy::Create(agent_config_, agent_->layout(), ToNamedTensors(agent_params_));
  CADP_CHECK(policy.ok()) << policy.status();
  return *std::move(policy);
}

template <typename T>
void BasicQLearner<T>::Save(nn::TensorArchive* archive) const {
  nn::SaveParameters(agent_params_, "learner.agent", archive);
  nn::SaveParameters(target_agent_params_, "learner.target_agent", archive);
  if (mixer_) {
    nn::SaveParameters(mixer_params_, "learner.mixer", archive);
    nn::SaveParameters(target_mixer_params_, "learner.target_mixer", archive);
  }
  optimizer_->SaveState("learner.optimizer", archive);
  archive->PutInt("learner.train_steps", train_steps_);
}

template <typename T>
absl::Status BasicQLearner<T>::Load(const nn::TensorArchive& archive) {
  ASSIGN_OR_RETURN(const int64_t steps, archive.GetInt("learner.train_steps"));
  RETURN_IF_ERROR(nn::LoadParameters(archive, "learner.agent", agent_params_));
  RETURN_IF_ERROR(nn::LoadParameters(archive, "learner.target_agent", target_agent_params_));
  if (mixer_) {
    RETURN_IF_ERROR(nn::LoadParameters(archive, "learner.mixer", mixer_params_));
    RETURN_IF_ERROR(nn::LoadParameters(archive, "learner.target_mixer", target_mixer_params_));
  }
  RETURN_IF_ERROR(optimizer_->LoadState(archive, "learner.optimizer"));
  train_steps_ = steps;
  for (auto& r : replicas_) {  // online weights are copied at every step
    RETURN_IF_ERROR(nn::CopyParameterValues(target_agent_params_, r->target_agent_params_));
    if (mixer_) {
      RETURN_IF_ERROR(nn::CopyParameterValues(target_mixer_params_, r->target_mixer_params_));
    }
  }
  return absl::OkStatus();
}

template <typename T>
void BasicQLearner<T>::PrepareBatch(const EpisodeBatch& batch) {
  const int B = batch.batch_size, Tm = batch.max_t, N = spec_.n_agents, A = spec_.n_actions;
  const int S = spec_.state_size;
  CADP_CHECK(B > 0 && Tm > 0) << "QLearner: empty batch";
  CADP_CHECK(batch.n_agents == N && batch.n_actions == A && batch.obs_size == spec_.obs_size &&
             batch.state_size == S)
      << "QLearner: the batch's sizes differ from the environment spec";
  const size_t slots = static_cast<size_t>(Tm) + 1;
  CADP_CHECK(batch.obs.size() == B * slots * N * spec_.obs_size &&
             batch.state.size() == B * slots * S &&
             batch.avail_actions.size() == B * slots * N * A &&
             batch.actions.size() == static_cast<size_t>(B) * Tm * N &&
             batch.reward.size() == static_cast<size_t>(B) * Tm &&
             batch.terminated.size() == static_cast<size_t>(B) * Tm &&
             batch.filled.size() == static_cast<size_t>(B) * Tm)
      << "QLearner: batch buffers do not match its sizes";
  BuildAgentInputs(agent_->layout(), batch, &x_);
  const Index TB = static_cast<Index>(Tm) * B;
  h0_.setZero(static_cast<Index>(B) * N, agent_config_.hidden_dim);
  states_cur_.resize(TB, S);
  states_next_.resize(TB, S);
  avail_.resize(static_cast<Index>(slots) * B * N, A);
  for (int t = 0; t <= Tm; ++t) {
    for (int b = 0; b < B; ++b) {
      const float* s = batch.state.data() + (static_cast<size_t>(b) * slots + t) * S;
      if (t < Tm) {
        for (int f = 0; f < S; ++f) states_cur_(static_cast<Index>(t) * B + b, f) = s[f];
      }
      if (t > 0) {
        for (int f = 0; f < S; ++f) states_next_(static_cast<Index>(t - 1) * B + b, f) = s[f];
      }
      for (int i = 0; i < N; ++i) {
        const uint8_t* av =
            batch.avail_actions.data() + ((static_cast<size_t>(b) * slots + t) * N + i) * A;
        const Index row = (static_cast<Index>(t) * B + b) * N + i;
        for (int a = 0; a < A; ++a) avail_(row, a) = av[a] ? T(1) : T(0);
      }
    }
  }
  if (agent_config_.kind == AgentKind::kCadp && agent_config_.mask_dead_agents) {
    key_mask_.resize(avail_.rows(), 1);
    for (Index r = 0; r < avail_.rows(); ++r) {
      bool other = false;
      for (int a = 1; a < A; ++a) other = other || avail_(r, a) != T(0);
      key_mask_(r, 0) = (other || avail_(r, 0) == T(0)) ? T(1) : T(0);
    }
  }
  actions_idx_.resize(static_cast<size_t>(TB) * N);
  mask_.resize(TB, 1);
  reward_.resize(TB, 1);
  terminated_.resize(TB, 1);
  for (int b = 0; b < B; ++b) {
    bool ended = false;
    for (int t = 0; t < Tm; ++t) {
      const size_t bt = static_cast<size_t>(b) * Tm + t;
      const Index row = static_cast<Index>(t) * B + b;
      mask_(row, 0) = (batch.filled[bt] && !ended) ? T(1) : T(0);
      reward_(row, 0) = batch.reward[bt];
      terminated_(row, 0) = batch.terminated[bt] ? T(1) : T(0);
      if (batch.terminated[bt]) ended = true;
      for (int i = 0; i < N; ++i) {
        int a = batch.actions[bt * N + i];
        if (a < 0 || a >= A) a = 0;  // padding
        actions_idx_[row * N + i] = a;
      }
    }
  }
}

template <typename T>
void BasicQLearner<T>::ComputeTargets(const EpisodeBatch& batch) {
  const int B = batch.batch_size, Tm = batch.max_t, N = spec_.n_agents, A = spec_.n_actions;
  const Index TB = static_cast<Index>(Tm) * B, BN = static_cast<Index>(B) * N;
  target_tape_.Reset();
  target_tape_.set_grad_enabled(false);
  auto tout = target_agent_->Forward(
      target_tape_, target_tape_.InputRef(&x_), target_tape_.InputRef(&h0_), Tm + 1, B,
      ExecutionMode::kCentralized, key_mask_.size() > 0 ? &key_mask_ : nullptr);
  const nn::Matrix<T>& tq = tout.q.value();
  // Next actions from slots 1..T: the online argmax (double Q) or the target's own.
  target_agent_qs_.resize(TB, N);
  const bool qplex = mixer_ && mixer_->needs_actions();
  if (qplex) {
    target_max_qs_.resize(TB, N);
    next_onehot_.setZero(TB, static_cast<Index>(N) * A);
  }
  next_actions_.resize(static_cast<size_t>(TB) * N);
  for (Index r = 0; r < TB * N; ++r) {
    const Index row = r + BN;  // slot t+1
    next_actions_[r] = config_.double_q ? next_actions_[r] : ArgmaxAvail(tq, avail_, row);
    target_agent_qs_(r / N, r % N) = tq(row, next_actions_[r]);
    if (qplex) {
      target_max_qs_(r / N, r % N) = tq(row, ArgmaxAvail(tq, avail_, row));
      next_onehot_(r / N, (r % N) * A + next_actions_[r]) = T(1);
    }
  }
  // Q_tot^- per transition (or per agent for IQL).
  if (mixer_) {
    MixerInput<T> in;
    in.agent_qs = target_tape_.InputRef(&target_agent_qs_);
    in.states = target_tape_.InputRef(&states_next_);
    in.actions_onehot = qplex ? &next_onehot_ : nullptr;
    in.max_agent_qs = qplex ? &target_max_qs_ : nullptr;
    target_tot_ = target_mixer_->Forward(target_tape_, in).q_tot.value();
  } else {
    target_tot_ = target_agent_qs_;
  }
  // Targets y [TB, C] with C = 1 (mixer) or N (IQL).
  const Index C = target_tot_.cols();
  const T gamma = static_cast<T>(config_.gamma);
  y_.resize(TB, C);
  if (config_.td_lambda == 0.0) {
    for (Index r = 0; r < TB; ++r) {
      for (Index c = 0; c < C; ++c) {
        y_(r, c) = reward_(r, 0) + gamma * (T(1) - terminated_(r, 0)) * target_tot_(r, c);
      }
    }
  } else {
    // TD(lambda), backwards per episode from its last valid slot L (G_L = Q_tot^-_L).
    const T lambda = static_cast<T>(config_.td_lambda);
    for (int b = 0; b < B; ++b) {
      int last = -1;
      for (int t = 0; t < Tm; ++t) {
        if (mask_(static_cast<Index>(t) * B + b, 0) != T(0)) last = t;
      }
      for (Index c = 0; c < C; ++c) {
        T g = 0;
        for (int t = Tm - 1; t >= 0; --t) {
          const Index r = static_cast<Index>(t) * B + b;
          if (t > last) {
            y_(r, c) = 0;
            continue;
          }
          const T next =
              t == last ? target_tot_(r, c) : (T(1) - lambda) * target_tot_(r, c) + lambda * g;
          g = reward_(r, 0) + gamma * (T(1) - terminated_(r, 0)) * next;
          y_(r, c) = g;
        }
      }
    }
  }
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
  auto out =
      agent_->Forward(tape_, tape_.InputRef(&x_), tape_.InputRef(&h0_), Tm + 1, B,
                      ExecutionMode::kCentralized, key_mask_.size() > 0 ? &key_mask_ : nullptr);
  const nn::Matrix<T>& q = out.q.value();
  if (config_.double_q) {
    next_actions_.resize(static_cast<size_t>(TB) * N);
    for (Index r = 0; r < TB * N; ++r) next_actions_[r] = ArgmaxAvail(q, avail_, r + BN);
  }
  ComputeTargets(batch);

  const MixerOutput<T> mixed = MixTaken(out.q, TB);
  const nn::Var<T> q_tot = mixed.q_tot;
  const nn::Matrix<T>* td_mask = &mask_;
  if (!mixer_) {
    mask_agents_ = mask_.replicate(1, N);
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
    const Index K = agent_config_.attention_heads;
    const Index rows = TB * K * N;
    diag_idx_.resize(static_cast<size_t>(out.confidence.rows()));
    for (size_t r = 0; r < diag_idx_.size(); ++r) diag_idx_[r] = static_cast<int>(r % N);
    nn::Var<T> diag = nn::SliceRows(nn::GatherCols(out.confidence, diag_idx_), 0, rows);
    nn::Var<T> per_step =
        nn::SumCols(nn::Reshape(nn::Log(nn::AddScalar(diag, T(1e-8))), TB, K * N));
    const double norm = pruning_.normalization == PruningNormalization::kMeanEntries
                            ? 1.0 / static_cast<double>(K * N * N)
                            : 1.0 / static_cast<double>(K);
    nn::Var<T> pruning = nn::Scale(nn::MaskedMean(per_step, mask_), static_cast<T>(-norm));
    stats.pruning_loss = static_cast<double>(pruning.value()(0, 0));
    const nn::Matrix<T>& dv = diag.value();
    double sum = 0, count = 0;
    for (Index r = 0; r < TB; ++r) {
      if (mask_(r, 0) == T(0)) continue;
      for (Index k = 0; k < K * N; ++k) sum += static_cast<double>(dv(r * K * N + k, 0));
      count += static_cast<double>(K * N);
    }
    stats.self_confidence = count > 0 ? sum / count : 1.0;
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
  const int N = spec_.n_agents, A = spec_.n_actions;
  nn::Var<T> taken = nn::Reshape(
      nn::GatherCols(nn::SliceRows(q_all, 0, transitions * N), actions_idx_), transitions, N);
  if (!mixer_) return {taken, {}};
  MixerInput<T> in;
  in.agent_qs = taken;
  in.states = tape_.InputRef(&states_cur_);
  if (mixer_->needs_actions()) {
    const nn::Matrix<T>& q = q_all.value();
    cur_onehot_.setZero(transitions, static_cast<Index>(N) * A);
    max_qs_.resize(transitions, N);
    for (Index r = 0; r < transitions * N; ++r) {
      cur_onehot_(r / N, (r % N) * A + actions_idx_[r]) = T(1);
      max_qs_(r / N, r % N) = q(r, ArgmaxAvail(q, avail_, r));
    }
    in.actions_onehot = &cur_onehot_;
    in.max_agent_qs = &max_qs_;
  }
  return mixer_->Forward(tape_, in);
}

template <typename T>
std::vector<double> BasicQLearner<T>::MixedQValues(const EpisodeBatch& batch) {
  PrepareBatch(batch);
  const int B = batch.batch_size, Tm = batch.max_t;
  const Index TB = static_cast<Index>(Tm) * B;
  tape_.Reset();
  tape_.set_grad_enabled(false);
  auto out =
      agent_->Forward(tape_, tape_.InputRef(&x_), tape_.InputRef(&h0_), Tm + 1, B,
                      ExecutionMode::kCentralized, key_mask_.size() > 0 ? &key_mask_ : nullptr);
  const nn::Matrix<T>& q_tot = MixTaken(out.q, TB).q_tot.value();
  const nn::Matrix<T> tot = mixer_ ? q_tot : nn::Matrix<T>(q_tot.rowwise().sum());
  tape_.set_grad_enabled(true);
  std::vector<double> values(static_cast<size_t>(TB));
  for (int b = 0; b < B; ++b) {
    for (int t = 0; t < Tm; ++t) {
      values[static_cast<size_t>(b) * Tm + t] =
          static_cast<double>(tot(static_cast<Index>(t) * B + b, 0));
    }
  }
  return values;
}

template <typename T>
LearnerStats BasicQLearner<T>::Train(const EpisodeBatch& batch, double pruning_weight) {
  LearnerStats stats = ComputeGradients(batch, pruning_weight);
  stats.grad_norm = nn::ClipGradNorm(params_, config_.grad_norm_clip);
  optimizer_->Step();
  stats.train_steps = ++train_steps_;
  const std::pair<const char*, double> values[] = {
      {"td_loss", stats.td_loss},           {"pruning_loss", stats.pruning_loss},
      {"grad_norm", stats.grad_norm},       {"q_taken_mean", stats.q_taken_mean},
      {"target_mean", stats.target_mean},   {"self_confidence", stats.self_confidence}};
  for (const LearnerMetric& m : metrics_) {
    for (const auto& [key, value] : values) {
      if (m.key == key) stats.metrics.push_back({m.key, value});
    }
  }
  return stats;
}

template class BasicQLearner<float>;
template class BasicQLearner<double>;

}  // namespace cadp
