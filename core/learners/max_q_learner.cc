#include "core/learners/max_q_learner.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/nn/ops.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {

using nn::Index;

namespace {

constexpr const char* kMetricKeys[] = {"loss",        "qmix_loss",    "central_loss",
                                       "grad_norm",   "q_taken_mean", "central_q_taken_mean",
                                       "target_mean", "weight_mean"};

}  // namespace

template <typename T>
absl::Status BasicMaxQLearner<T>::Validate(const AgentConfig& agent, const MixerConfig& mixer,
                                           const LearnerConfig& learner,
                                           const EnvironmentSpec& spec) {
  RETURN_IF_ERROR(ValidateAgentConfig(agent, spec.n_agents, spec.n_actions, spec.obs_size));
  if (agent.kind != AgentKind::kRnn) {
    return absl::InvalidArgumentError(
        "agent.kind: the max_q_learner trains PyMARL's RNN agent (AGENT_KIND_RNN); CADP agents "
        "train with the q_learner");
  }
  if (mixer.name != "qmix" && mixer.name != "vdn") {
    return absl::InvalidArgumentError(absl::StrCat(
        "mixer.name: the max_q_learner mixes Q_tot with qmix or vdn (as oxwhirl/wqmix), not '",
        mixer.name, "'"));
  }
  RETURN_IF_ERROR(ValidateMixerConfig(mixer, spec));
  RETURN_IF_ERROR(ValidateLearnerConfig(learner));
  if (!learner.double_q) {
    return absl::InvalidArgumentError(
        "learner.double_q: the max_q_learner bootstraps Q-hat* at the QMIX agents' greedy "
        "actions (double Q; oxwhirl/wqmix has no other mode)");
  }
  if (spec.state_size <= 0) {
    return absl::InvalidArgumentError("the max_q_learner's central mixer needs a state");
  }
  const WqmixConfig& w = learner.wqmix;
  if (w.weighting != WqmixWeighting::kOptimistic && w.weighting != WqmixWeighting::kCentral) {
    return absl::InvalidArgumentError("learner.wqmix.weighting: unknown weighting");
  }
  if (!(w.alpha > 0 && w.alpha <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("learner.wqmix.alpha must be in (0, 1] (1 is QMIX), got ", w.alpha));
  }
  for (auto [path, v] : {std::pair{"learner.wqmix.qmix_loss_coef", w.qmix_loss_coef},
                         std::pair{"learner.wqmix.central_loss_coef", w.central_loss_coef}}) {
    if (!(v >= 0) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(absl::StrCat(path, " must be finite and >= 0, got ", v));
    }
  }
  for (auto [path, v] : {std::pair{"learner.wqmix.central_embed_dim", w.central_embed_dim},
                         std::pair{"learner.wqmix.central_hidden_dim", w.central_hidden_dim}}) {
    if (v < 1 || v > 4096) {
      return absl::InvalidArgumentError(absl::StrCat(path, " must be in [1, 4096], got ", v));
    }
  }
  return absl::OkStatus();
}

template <typename T>
absl::StatusOr<std::unique_ptr<BasicMaxQLearner<T>>> BasicMaxQLearner<T>::Create(
    const AgentConfig& agent, const MixerConfig& mixer, const LearnerConfig& learner,
    const EnvironmentSpec& spec, uint64_t seed) {
  RETURN_IF_ERROR(Validate(agent, mixer, learner, spec));
  std::unique_ptr<BasicMaxQLearner> l(new BasicMaxQLearner());
  l->agent_config_ = agent;
  l->central_config_ = agent;
  l->central_config_.hidden_dim = learner.wqmix.central_hidden_dim;
  l->config_ = learner;
  l->spec_ = spec;
  const int N = spec.n_agents, A = spec.n_actions, O = spec.obs_size;
  // wqmix's construction order: the QMIX agent, its mixer, the central agent, the central mixer.
  Rng rng(seed);
  l->agent_ = std::make_unique<AgentNetwork<T>>(agent, N, A, O, &rng);
  ASSIGN_OR_RETURN(l->mixer_, MakeMixer<T>(mixer, spec, &rng));
  l->central_agent_ = std::make_unique<AgentNetwork<T>>(l->central_config_, N, A, O, &rng);
  l->central_mixer_ =
      std::make_unique<FeedForwardMixer<T>>(learner.wqmix.central_embed_dim, spec, &rng);
  Rng target_rng(seed + 1);  // overwritten by UpdateTargets below
  l->target_central_agent_ =
      std::make_unique<AgentNetwork<T>>(l->central_config_, N, A, O, &target_rng);
  l->target_central_mixer_ =
      std::make_unique<FeedForwardMixer<T>>(learner.wqmix.central_embed_dim, spec, &target_rng);
  l->InitNetworks(l->agent_.get(),
                  {{"agent", l->agent_->NamedParameters(), {}},
                   {"mixer", l->mixer_->NamedParameters(), {}},
                   {"central_agent", l->central_agent_->NamedParameters(),
                    l->target_central_agent_->NamedParameters()},
                   {"central_mixer", l->central_mixer_->NamedParameters(),
                    l->target_central_mixer_->NamedParameters()}},
                  learner, MetricsOf(kMetricKeys));
  return l;
}

template <typename T>
nn::Var<T> BasicMaxQLearner<T>::QTotTaken(nn::Var<T>* q_values) {
  auto out = UnrollAgent(*agent_, tape_, data_, ExecutionMode::kDecentralized, &h0_);
  if (q_values != nullptr) *q_values = out.q;
  return MixChosen(*mixer_, tape_, TakenQValues(out.q, data_), &data_.states_cur, data_.actions,
                   out.q.value(), data_.avail, 0, &mix_scratch_)
      .q_tot;
}

template <typename T>
nn::Var<T> BasicMaxQLearner<T>::CentralTaken() {
  auto out =
      UnrollAgent(*central_agent_, tape_, data_, ExecutionMode::kDecentralized, &central_h0_);
  return central_mixer_
      ->Forward(tape_, {TakenQValues(out.q, data_), tape_.InputRef(&data_.states_cur)})
      .q_tot;
}

template <typename T>
MaxQStats BasicMaxQLearner<T>::ComputeGradients(const EpisodeBatch& batch) {
  data_.Fill(agent_->layout(), agent_config_, spec_, batch);
  const int B = data_.B, Tm = data_.max_t, N = spec_.n_agents;
  const Index TB = data_.transitions(), BN = static_cast<Index>(B) * N;
  tape_.Reset();
  tape_.set_grad_enabled(true);
  // Q_tot and Q-hat* of the taken actions, and the QMIX agents' greedy actions at every slot.
  nn::Var<T> q_all;
  nn::Var<T> q_tot = QTotTaken(&q_all);
  GreedyActions(q_all.value(), data_.avail, 0, (Tm + 1) * BN, &greedy_);
  nn::Var<T> central_q = CentralTaken();

  // Targets from the target Q-hat* at u-hat_{t+1}; CW also reads it at (s_t, u-hat_t).
  target_tape_.Reset();
  target_tape_.set_grad_enabled(false);
  auto tout = UnrollAgent(*target_central_agent_, target_tape_, data_,
                          ExecutionMode::kDecentralized, &central_h0_);
  const nn::Matrix<T>& tq = tout.q.value();
  next_greedy_.assign(greedy_.begin() + BN, greedy_.end());
  GatherChosen(tq, BN, next_greedy_, TB, N, &next_utilities_);
  target_next_ = target_central_mixer_
                     ->Forward(target_tape_, {target_tape_.InputRef(&next_utilities_),
                                              target_tape_.InputRef(&data_.states_next)})
                     .q_tot.value();
  TdTargets(data_, target_next_, config_.gamma, config_.td_lambda, &y_);

  const WqmixConfig& w = config_.wqmix;
  const T alpha = static_cast<T>(w.alpha);
  const nn::Matrix<T>& qt = q_tot.value();
  weights_.resize(TB, 1);
  if (w.weighting == WqmixWeighting::kOptimistic) {
    // Full weight where Q_tot underestimates the target.
    for (Index r = 0; r < TB; ++r) weights_(r, 0) = qt(r, 0) - y_(r, 0) < T(0) ? T(1) : alpha;
  } else {
    GatherChosen(tq, 0, greedy_, TB, N, &greedy_utilities_);
    target_greedy_ = target_central_mixer_
                         ->Forward(target_tape_, {target_tape_.InputRef(&greedy_utilities_),
                                                  target_tape_.InputRef(&data_.states_cur)})
                         .q_tot.value();
    for (Index r = 0; r < TB; ++r) {
      bool greedy = true;
      for (int i = 0; i < N; ++i) greedy = greedy && data_.actions[r * N + i] == greedy_[r * N + i];
      weights_(r, 0) = greedy || y_(r, 0) > target_greedy_(r, 0) ? T(1) : alpha;
    }
  }

  nn::Var<T> y = tape_.InputRef(&y_);
  nn::Var<T> qmix_loss =
      nn::MaskedMean(nn::MulConst(nn::Square(nn::Sub(q_tot, y)), weights_), data_.mask);
  nn::Var<T> central_loss = nn::MaskedMean(nn::Square(nn::Sub(central_q, y)), data_.mask);
  nn::Var<T> loss = nn::Add(nn::Scale(qmix_loss, static_cast<T>(w.qmix_loss_coef)),
                            nn::Scale(central_loss, static_cast<T>(w.central_loss_coef)));
  nn::ZeroGrad(params_);
  tape_.Backward(loss);

  MaxQStats stats;
  stats.loss = static_cast<double>(loss.value()(0, 0));
  stats.qmix_loss = static_cast<double>(qmix_loss.value()(0, 0));
  stats.central_loss = static_cast<double>(central_loss.value()(0, 0));
  stats.grad_norm = nn::GlobalGradNorm(params_);
  stats.td_error_abs = MaskedAverage(nn::Matrix<T>((qt - y_).cwiseAbs()), data_.mask);
  stats.q_taken_mean = MaskedAverage(qt, data_.mask);
  stats.central_q_taken_mean = MaskedAverage(central_q.value(), data_.mask);
  stats.target_mean = MaskedAverage(y_, data_.mask);
  stats.weight_mean = MaskedAverage(weights_, data_.mask);
  stats.train_steps = train_steps_;
  return stats;
}

template <typename T>
MaxQStats BasicMaxQLearner<T>::Train(const EpisodeBatch& batch, double /*pruning_weight*/) {
  MaxQStats stats = ComputeGradients(batch);
  stats.grad_norm = this->StepOptimizer();
  stats.train_steps = train_steps_;
  const double values[] = {stats.loss,        stats.qmix_loss,    stats.central_loss,
                           stats.grad_norm,   stats.q_taken_mean, stats.central_q_taken_mean,
                           stats.target_mean, stats.weight_mean};
  stats.metrics = NamedValues(kMetricKeys, values);
  return stats;
}

template <typename T>
std::vector<double> BasicMaxQLearner<T>::TakenValues(const EpisodeBatch& batch, bool central) {
  data_.Fill(agent_->layout(), agent_config_, spec_, batch);
  tape_.Reset();
  tape_.set_grad_enabled(false);
  const nn::Matrix<T> values = (central ? CentralTaken() : QTotTaken(nullptr)).value();
  tape_.set_grad_enabled(true);
  return EpisodeMajor(values, data_.B, data_.max_t);
}

template <typename T>
std::vector<double> BasicMaxQLearner<T>::MixedQValues(const EpisodeBatch& batch) {
  return TakenValues(batch, false);
}

template <typename T>
std::vector<double> BasicMaxQLearner<T>::CentralQValues(const EpisodeBatch& batch) {
  return TakenValues(batch, true);
}

template class BasicMaxQLearner<float>;
template class BasicMaxQLearner<double>;

}  // namespace cadp
