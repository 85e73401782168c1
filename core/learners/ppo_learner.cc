#include "core/learners/ppo_learner.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "core/envs/episode_batch.h"
#include "core/learners/pruning_loss.h"
#include "core/nn/ops.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

using nn::Index;

// on-policy's mask for unavailable actions' logits: large and finite, so the entropy has no NaN.
constexpr double kUnavailableLogit = -1e10;

}  // namespace

void Rollout::Resize(int e, int l, int n, int a, int actor_in, int critic_in, int h) {
  envs = e;
  steps = l;
  n_agents = n;
  n_actions = a;
  actor_inputs = actor_in;
  critic_inputs = critic_in;
  hidden = h;
  const size_t slots = static_cast<size_t>(l + 1) * e * n, rows = static_cast<size_t>(l) * e * n;
  actor_x.assign(slots * actor_in, 0.0f);
  critic_x.assign(slots * critic_in, 0.0f);
  avail.assign(slots * a, 0);
  actor_h.assign(slots * h, 0.0f);
  critic_h.assign(slots * h, 0.0f);
  values.assign(slots, 0.0f);
  actions.assign(rows, 0);
  log_probs.assign(rows, 0.0f);
  rewards.assign(static_cast<size_t>(l) * e, 0.0f);
  next_masks.assign(static_cast<size_t>(l) * e, 0.0f);
  starts.assign(static_cast<size_t>(l) * e, 0);
}

int64_t Rollout::Bytes(int e, int l, int n, int a, int actor_in, int critic_in, int h) {
  const int64_t slots = static_cast<int64_t>(l + 1) * e * n, rows = static_cast<int64_t>(l) * e * n;
  return slots * (4 * (actor_in + critic_in + 2 * h + 1) + a) + rows * (4 + 4) + l * e * 9;
}

template <typename T>
absl::StatusOr<std::unique_ptr<BasicPpoLearner<T>>> BasicPpoLearner<T>::Create(
    const AgentConfig& agent, const LearnerConfig& learner, const PruningConfig& pruning,
    const EnvironmentSpec& spec, uint64_t seed) {
  const auto bad = [](absl::string_view field, absl::string_view rule) {
    return absl::InvalidArgumentError(absl::StrCat(field, " ", rule));
  };
  if (agent.architecture != AgentArchitecture::kMappo) {
    return bad("agent.architecture", "must be AGENT_ARCHITECTURE_MAPPO for the mappo learner");
  }
  RETURN_IF_ERROR(ValidateAgentConfig(agent, spec.n_agents, spec.n_actions, spec.obs_size));
  const PpoConfig& p = learner.ppo;
  if (p.rollout_length < 1) return bad("learner.ppo.rollout_length", "must be positive");
  if (p.epochs < 1) return bad("learner.ppo.epochs", "must be positive");
  if (p.num_mini_batch < 1) return bad("learner.ppo.num_mini_batch", "must be positive");
  if (p.chunk_length < 1) return bad("learner.ppo.chunk_length", "must be positive");
  if (!(p.clip > 0 && p.clip < 1)) return bad("learner.ppo.clip", "must be in (0, 1)");
  if (!(p.entropy_coef >= 0)) return bad("learner.ppo.entropy_coef", "must be >= 0");
  if (!(p.value_loss_coef >= 0)) return bad("learner.ppo.value_loss_coef", "must be >= 0");
  if (!(p.huber_delta > 0)) return bad("learner.ppo.huber_delta", "must be positive");
  if (!(p.critic_lr > 0)) return bad("learner.ppo.critic_lr", "must be positive");
  if (!(p.adam_eps > 0)) return bad("learner.ppo.adam_eps", "must be positive");
  if (!(p.gae_lambda >= 0 && p.gae_lambda <= 1)) {
    return bad("learner.ppo.gae_lambda", "must be in [0, 1]");
  }
  if (learner.optimizer != OptimizerKind::kAdam) {
    return bad("learner.optimizer", "must be OPTIMIZER_ADAM for the mappo learner (on-policy's)");
  }

  std::unique_ptr<BasicPpoLearner> l(new BasicPpoLearner());
  l->agent_config_ = agent;
  l->config_ = learner;
  l->pruning_ = pruning;
  l->spec_ = spec;
  l->critic_input_ = p.agent_specific_state ? CriticInput::kAgentSpecific : CriticInput::kStateId;
  Rng rng = Rng(seed).Fork(4);
  l->actor_ = std::make_unique<AgentNetwork<T>>(agent, spec.n_agents, spec.n_actions,
                                                spec.obs_size, &rng);
  l->critic_ = std::make_unique<CriticNetwork<T>>(
      CriticInputSize(l->critic_input_, spec.n_agents, spec.obs_size, spec.state_size),
      agent.hidden_dim, agent.recurrent, &rng);
  l->actor_params_ = l->actor_->NamedParameters();
  l->critic_params_ = l->critic_->NamedParameters();
  l->actor_adam_ = std::make_unique<nn::Adam<T>>(
      l->actor_params_, nn::AdamOptions{.lr = learner.lr, .eps = p.adam_eps});
  l->critic_adam_ = std::make_unique<nn::Adam<T>>(
      l->critic_params_, nn::AdamOptions{.lr = p.critic_lr, .eps = p.adam_eps});
  static const char* const kKeys[] = {"policy_loss",   "value_loss",      "entropy",
                                      "ratio",         "approx_kl",       "clip_fraction",
                                      "actor_grad_norm", "critic_grad_norm"};
  l->metrics_ = MetricsOf(kKeys);
  if (agent.kind == AgentKind::kCadp) {
    l->metrics_.push_back({"pruning_loss", "window.pruning_loss"});
    l->metrics_.push_back({"self_confidence", "window.self_conf"});
  }
  return l;
}

template <typename T>
void BasicPpoLearner<T>::ComputeReturns(const Rollout& r, std::vector<double>* returns,
                                        std::vector<double>* advantages) const {
  const int E = r.envs, L = r.steps, N = r.n_agents;
  returns->assign(static_cast<size_t>(L) * E * N, 0.0);
  advantages->assign(returns->size(), 0.0);
  std::vector<double> rewards(L), values(L + 1), masks(L), adv(L), ret(L);
  for (int e = 0; e < E; ++e) {
    for (int t = 0; t < L; ++t) {
      rewards[t] = r.rewards[static_cast<size_t>(t) * E + e];
      masks[t] = r.next_masks[static_cast<size_t>(t) * E + e];
    }
    for (int i = 0; i < N; ++i) {
      for (int t = 0; t <= L; ++t) {
        values[t] = value_norm_.Denormalize(r.values[r.row(t, e, i)]);
      }
      ComputeGae(rewards, values, masks, config_.gamma, config_.ppo.gae_lambda,
                 absl::MakeSpan(adv), absl::MakeSpan(ret));
      for (int t = 0; t < L; ++t) {
        (*advantages)[r.row(t, e, i)] = adv[t];
        (*returns)[r.row(t, e, i)] = ret[t];
      }
    }
  }
  std::vector<float> active(returns->size());
  for (size_t k = 0; k < active.size(); ++k) {
    active[k] = IsDeadAgent(&r.avail[k * r.n_actions], r.n_actions) ? 0.0f : 1.0f;
  }
  NormalizeAdvantages(absl::MakeSpan(*advantages), active);
}

template <typename T>
std::vector<typename BasicPpoLearner<T>::Chunk> BasicPpoLearner<T>::CutChunks(
    const Rollout& r) const {
  std::vector<Chunk> chunks;
  const int Lc = config_.ppo.chunk_length;
  for (int e = 0; e < r.envs; ++e) {
    int t = 0;
    while (t < r.steps) {
      Chunk c{e, t, 0};
      while (t < r.steps && c.length < Lc &&
             !(c.length > 0 && r.starts[static_cast<size_t>(t) * r.envs + e] != 0)) {
        ++t;
        ++c.length;
      }
      chunks.push_back(c);
    }
  }
  return chunks;
}

template <typename T>
void BasicPpoLearner<T>::Gather(const Rollout& r, const std::vector<double>& returns,
                                const std::vector<double>& advantages,
                                const std::vector<Chunk>& chunks, PpoMinibatch<T>* mb) const {
  const Index G = static_cast<Index>(chunks.size()), S = config_.ppo.chunk_length;
  const Index N = r.n_agents, A = r.n_actions, H = r.hidden;
  const Index rows = S * G * N;
  mb->steps = S;
  mb->chunks = G;
  mb->actor_x.setZero(rows, r.actor_inputs);
  mb->critic_x.setZero(rows, r.critic_inputs);
  mb->actor_h0.resize(G * N, H);
  mb->critic_h0.resize(G * N, H);
  mb->avail_penalty.setZero(rows, A);
  mb->actions.assign(rows, 0);
  for (nn::Matrix<T>* m : {&mb->old_log_probs, &mb->old_values, &mb->returns, &mb->advantages,
                           &mb->policy_mask, &mb->value_mask}) {
    m->setZero(rows, 1);
  }
  mb->step_mask.setZero(S * G, 1);
  const PpoConfig& p = config_.ppo;
  for (Index g = 0; g < G; ++g) {
    const Chunk& c = chunks[g];
    for (Index i = 0; i < N; ++i) {
      const size_t src = r.row(c.start, c.env, static_cast<int>(i));
      for (Index h = 0; h < H; ++h) {
        mb->actor_h0(g * N + i, h) = static_cast<T>(r.actor_h[src * H + h]);
        mb->critic_h0(g * N + i, h) = static_cast<T>(r.critic_h[src * H + h]);
      }
    }
    for (Index k = 0; k < c.length; ++k) {
      mb->step_mask(k * G + g, 0) = T(1);
      for (Index i = 0; i < N; ++i) {
        const Index row = (k * G + g) * N + i;
        const size_t src = r.row(c.start + static_cast<int>(k), c.env, static_cast<int>(i));
        for (Index f = 0; f < r.actor_inputs; ++f) {
          mb->actor_x(row, f) = static_cast<T>(r.actor_x[src * r.actor_inputs + f]);
        }
        for (Index f = 0; f < r.critic_inputs; ++f) {
          mb->critic_x(row, f) = static_cast<T>(r.critic_x[src * r.critic_inputs + f]);
        }
        const uint8_t* avail = &r.avail[src * A];
        for (Index a = 0; a < A; ++a) {
          mb->avail_penalty(row, a) = avail[a] != 0 ? T(0) : static_cast<T>(kUnavailableLogit);
        }
        mb->actions[row] = r.actions[src];
        mb->old_log_probs(row, 0) = static_cast<T>(r.log_probs[src]);
        mb->old_values(row, 0) = static_cast<T>(r.values[src]);
        mb->returns(row, 0) = static_cast<T>(returns[src]);
        mb->advantages(row, 0) = static_cast<T>(advantages[src]);
        const T active = IsDeadAgent(avail, static_cast<int>(A)) ? T(0) : T(1);
        mb->policy_mask(row, 0) = p.policy_active_masks ? active : T(1);
        mb->value_mask(row, 0) = p.value_active_masks ? active : T(1);
      }
    }
  }
}

template <typename T>
PpoStats BasicPpoLearner<T>::ComputeGradients(const PpoMinibatch<T>& mb, double pruning_weight) {
  const PpoConfig& p = config_.ppo;
  const Index N = spec_.n_agents, rows = mb.steps * mb.chunks * N;
  // ValueNorm's update on the minibatch's returns at real steps, before they are normalised.
  std::vector<float> real_returns;  // ValueNorm's statistics read float32, as on-policy's
  real_returns.reserve(rows);
  for (Index r = 0; r < rows; ++r) {
    if (mb.step_mask(r / N, 0) != T(0)) real_returns.push_back(static_cast<float>(mb.returns(r, 0)));
  }
  if (!real_returns.empty()) value_norm_.Update(real_returns);
  nn::Matrix<T> targets(rows, 1);
  for (Index r = 0; r < rows; ++r) {
    targets(r, 0) = static_cast<T>(value_norm_.Normalize(static_cast<double>(mb.returns(r, 0))));
  }

  tape_.Reset();
  nn::Tape<T>& tape = tape_;
  const ExecutionMode mode =
      actor_->has_attention() ? ExecutionMode::kCentralized : ExecutionMode::kDecentralized;
  auto out = actor_->Forward(tape, tape.InputRef(&mb.actor_x), tape.InputRef(&mb.actor_h0),
                             mb.steps, mb.chunks, mode);
  nn::Var<T> log_pi = nn::LogSoftmax(nn::Add(out.q, tape.InputRef(&mb.avail_penalty)));
  nn::Var<T> taken = nn::GatherCols(log_pi, mb.actions);
  nn::Var<T> policy_loss =
      nn::PpoClipLoss(taken, mb.old_log_probs, mb.advantages, mb.policy_mask, static_cast<T>(p.clip));
  // H(pi) = -sum_a pi(a) log pi(a); unavailable actions have pi = 0 exactly and add 0.
  nn::Var<T> entropy =
      nn::Scale(nn::MaskedMean(nn::SumCols(nn::Mul(nn::Exp(log_pi), log_pi)), mb.policy_mask), T(-1));
  nn::Var<T> actor_loss =
      nn::Sub(policy_loss, nn::Scale(entropy, static_cast<T>(p.entropy_coef)));

  PpoStats stats;
  if (out.confidence.valid()) {
    const PruningTerm<T> pruning =
        PruningLoss(out.confidence, mb.steps * mb.chunks, agent_config_.attention_heads,
                    static_cast<int>(N), mb.step_mask, pruning_.normalization, &diag_idx_);
    stats.pruning_loss = static_cast<double>(pruning.loss.value()(0, 0));
    stats.self_confidence = pruning.self_confidence;
    if (pruning_weight != 0.0) {
      actor_loss = nn::Add(actor_loss, nn::Scale(pruning.loss, static_cast<T>(pruning_weight)));
    }
  }

  auto critic_out =
      critic_->Forward(tape, tape.InputRef(&mb.critic_x), tape.InputRef(&mb.critic_h0), mb.steps);
  nn::Var<T> value_loss =
      nn::Scale(nn::ClippedValueLoss(critic_out.value, mb.old_values, targets, mb.value_mask,
                                     static_cast<T>(p.clip), static_cast<T>(p.huber_delta)),
                static_cast<T>(p.value_loss_coef));
  // The networks share no parameter, so one backward gives each its own loss's gradient.
  nn::ZeroGrad(actor_params_);
  nn::ZeroGrad(critic_params_);
  tape.Backward(nn::Add(actor_loss, value_loss));

  stats.policy_loss = static_cast<double>(policy_loss.value()(0, 0));
  stats.value_loss = static_cast<double>(value_loss.value()(0, 0));
  stats.entropy = static_cast<double>(entropy.value()(0, 0));
  double mask_sum = 0, ratio = 0, kl = 0, clipped = 0;
  for (Index r = 0; r < rows; ++r) {
    const double m = static_cast<double>(mb.policy_mask(r, 0));
    if (m == 0) continue;
    const double diff =
        static_cast<double>(taken.value()(r, 0)) - static_cast<double>(mb.old_log_probs(r, 0));
    const double rho = std::exp(diff);
    mask_sum += m;
    ratio += m * rho;
    kl += m * -diff;
    clipped += m * (std::abs(rho - 1) > p.clip ? 1.0 : 0.0);
  }
  if (mask_sum > 0) {
    stats.ratio = ratio / mask_sum;
    stats.approx_kl = kl / mask_sum;
    stats.clip_fraction = clipped / mask_sum;
  }
  stats.actor_grad_norm = nn::GlobalGradNorm(actor_params_);
  stats.critic_grad_norm = nn::GlobalGradNorm(critic_params_);
  stats.minibatches = 1;
  return stats;
}

template <typename T>
PpoStats BasicPpoLearner<T>::Train(const Rollout& rollout, double pruning_weight, Rng& rng) {
  const PpoConfig& p = config_.ppo;
  std::vector<double> returns, advantages;
  ComputeReturns(rollout, &returns, &advantages);
  const std::vector<Chunk> chunks = CutChunks(rollout);
  std::vector<size_t> order(chunks.size());
  PpoMinibatch<T> mb;
  std::vector<Chunk> part;
  PpoStats total;
  total.self_confidence = 0;
  for (int epoch = 0; epoch < p.epochs; ++epoch) {
    std::iota(order.begin(), order.end(), size_t{0});
    for (size_t k = order.size(); k > 1; --k) {  // Fisher-Yates on the learner's stream
      std::swap(order[k - 1], order[rng.UniformInt(k)]);
    }
    const size_t M = static_cast<size_t>(p.num_mini_batch);
    for (size_t m = 0; m < M; ++m) {
      const size_t begin = m * order.size() / M, end = (m + 1) * order.size() / M;
      if (begin == end) continue;
      part.clear();
      for (size_t k = begin; k < end; ++k) part.push_back(chunks[order[k]]);
      Gather(rollout, returns, advantages, part, &mb);
      const PpoStats s = ComputeGradients(mb, pruning_weight);
      nn::ClipGradNorm(actor_params_, config_.grad_norm_clip);
      actor_adam_->Step();
      nn::ClipGradNorm(critic_params_, config_.grad_norm_clip);
      critic_adam_->Step();
      ++train_steps_;
      total.policy_loss += s.policy_loss;
      total.value_loss += s.value_loss;
      total.entropy += s.entropy;
      total.ratio += s.ratio;
      total.approx_kl += s.approx_kl;
      total.clip_fraction += s.clip_fraction;
      total.actor_grad_norm += s.actor_grad_norm;
      total.critic_grad_norm += s.critic_grad_norm;
      total.pruning_loss += s.pruning_loss;
      total.self_confidence += s.self_confidence;
      ++total.minibatches;
    }
  }
  const double n = std::max(1, total.minibatches);
  double* fields[] = {&total.policy_loss,     &total.value_loss,       &total.entropy,
                      &total.ratio,           &total.approx_kl,        &total.clip_fraction,
                      &total.actor_grad_norm, &total.critic_grad_norm, &total.pruning_loss,
                      &total.self_confidence};
  for (double* f : fields) *f /= n;
  total.train_steps = train_steps_;
  const double values[] = {total.policy_loss,     total.value_loss,      total.entropy,
                           total.ratio,           total.approx_kl,       total.clip_fraction,
                           total.actor_grad_norm, total.critic_grad_norm, total.pruning_loss,
                           total.self_confidence};
  for (size_t k = 0; k < metrics_.size(); ++k) total.metrics.push_back({metrics_[k].key, values[k]});
  return total;
}

template <typename T>
void BasicPpoLearner<T>::CriticStep(const float* x, int rows, const float* h_in, float* values,
                                    float* h_out) {
  const Index C = critic_->input_size(), H = critic_->hidden_size();
  critic_x_.resize(rows, C);
  critic_h_.resize(rows, H);
  for (Index k = 0; k < rows * C; ++k) critic_x_.data()[k] = static_cast<T>(x[k]);
  for (Index k = 0; k < rows * H; ++k) critic_h_.data()[k] = static_cast<T>(h_in[k]);
  critic_tape_.Reset();
  auto out = critic_->Forward(critic_tape_, critic_tape_.InputRef(&critic_x_),
                              critic_tape_.InputRef(&critic_h_), 1);
  for (Index r = 0; r < rows; ++r) values[r] = static_cast<float>(out.value.value()(r, 0));
  if (out.hidden.valid()) {
    for (Index k = 0; k < rows * H; ++k) h_out[k] = static_cast<float>(out.hidden.value().data()[k]);
  } else if (h_out != h_in) {
    std::copy(h_in, h_in + rows * H, h_out);
  }
}

template <typename T>
std::shared_ptr<const Policy> BasicPpoLearner<T>::Snapshot() const {
  return Policy::FromNetwork(*actor_, ActionOutput::kLogits);
}

template <typename T>
void BasicPpoLearner<T>::Save(nn::TensorArchive* archive) const {
  nn::SaveParameters(actor_params_, "learner.actor", archive);
  nn::SaveParameters(critic_params_, "learner.critic", archive);
  actor_adam_->SaveState("learner.actor_optimizer", archive);
  critic_adam_->SaveState("learner.critic_optimizer", archive);
  value_norm_.Save("learner.value_norm", archive);
  archive->PutInt("learner.train_steps", train_steps_);
}

template <typename T>
absl::Status BasicPpoLearner<T>::Load(const nn::TensorArchive& archive) {
  ASSIGN_OR_RETURN(const int64_t steps, archive.GetInt("learner.train_steps"));
  RETURN_IF_ERROR(nn::LoadParameters(archive, "learner.actor", actor_params_));
  RETURN_IF_ERROR(nn::LoadParameters(archive, "learner.critic", critic_params_));
  RETURN_IF_ERROR(actor_adam_->LoadState(archive, "learner.actor_optimizer"));
  RETURN_IF_ERROR(critic_adam_->LoadState(archive, "learner.critic_optimizer"));
  RETURN_IF_ERROR(value_norm_.Load("learner.value_norm", archive));
  train_steps_ = steps;
  return absl::OkStatus();
}

template class BasicPpoLearner<float>;
template class BasicPpoLearner<double>;

}  // namespace cadp
