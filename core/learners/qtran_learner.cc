#include "core/learners/qtran_learner.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/nn/ops.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {

using nn::Index;

namespace {

constexpr const char* kMetricKeys[] = {"loss",      "td_loss",      "opt_loss",    "nopt_loss",
                                       "grad_norm", "q_taken_mean", "target_mean", "v_mean"};

}  // namespace

template <typename T>
absl::Status BasicQtranLearner<T>::Validate(const AgentConfig& agent, const LearnerConfig& learner,
                                            const EnvironmentSpec& spec) {
  RETURN_IF_ERROR(ValidateAgentConfig(agent, spec.n_agents, spec.n_actions, spec.obs_size));
  if (agent.kind != AgentKind::kRnn) {
    return absl::InvalidArgumentError(
        "agent.kind: the qtran_learner trains PyMARL's RNN agent (AGENT_KIND_RNN); CADP agents "
        "train with the q_learner");
  }
  RETURN_IF_ERROR(ValidateLearnerConfig(learner));
  if (spec.state_size <= 0) {
    return absl::InvalidArgumentError("the qtran_learner's V_jt and Q_jt need a state");
  }
  const QtranConfig& q = learner.qtran;
  for (auto [path, v] : {std::pair{"learner.qtran.lambda_opt", q.lambda_opt},
                         std::pair{"learner.qtran.lambda_nopt", q.lambda_nopt}}) {
    if (!(v >= 0) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(absl::StrCat(path, " must be finite and >= 0, got ", v));
    }
  }
  if (q.embed_dim < 1 || q.embed_dim > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("learner.qtran.embed_dim must be in [1, 4096], got ", q.embed_dim));
  }
  if (q.network_size != QtranNetworkSize::kSmall && q.network_size != QtranNetworkSize::kBig) {
    return absl::InvalidArgumentError("learner.qtran.network_size: unknown size");
  }
  return absl::OkStatus();
}

template <typename T>
absl::StatusOr<std::unique_ptr<BasicQtranLearner<T>>> BasicQtranLearner<T>::Create(
    const AgentConfig& agent, const LearnerConfig& learner, const EnvironmentSpec& spec,
    uint64_t seed) {
  RETURN_IF_ERROR(Validate(agent, learner, spec));
  std::unique_ptr<BasicQtranLearner> l(new BasicQtranLearner());
  l->agent_config_ = agent;
  l->config_ = learner;
  l->spec_ = spec;
  const int N = spec.n_agents, A = spec.n_actions, O = spec.obs_size;
  const QtranConfig& q = learner.qtran;
  const bool big = q.network_size == QtranNetworkSize::kBig;
  Rng rng(seed);
  l->agent_ = std::make_unique<AgentNetwork<T>>(agent, N, A, O, &rng);
  l->mixer_ =
      std::make_unique<QtranJointNetwork<T>>(q.embed_dim, big, agent.hidden_dim, spec, &rng);
  Rng target_rng(seed + 1);  // overwritten by UpdateTargets below
  l->target_agent_ = std::make_unique<AgentNetwork<T>>(agent, N, A, O, &target_rng);
  l->target_mixer_ =
      std::make_unique<QtranJointNetwork<T>>(q.embed_dim, big, agent.hidden_dim, spec, &target_rng);
  l->InitNetworks(l->agent_.get(),
                  {{"agent", l->agent_->NamedParameters(), l->target_agent_->NamedParameters()},
                   {"mixer", l->mixer_->NamedParameters(), l->target_mixer_->NamedParameters()}},
                  learner, MetricsOf(kMetricKeys));
  return l;
}

template <typename T>
void BasicQtranLearner<T>::OneHot(const std::vector<int>& actions, nn::Matrix<T>* out) const {
  out->setZero(static_cast<Index>(actions.size()), spec_.n_actions);
  for (size_t k = 0; k < actions.size(); ++k) (*out)(static_cast<Index>(k), actions[k]) = T(1);
}

template <typename T>
QtranStats BasicQtranLearner<T>::ComputeGradients(const EpisodeBatch& batch) {
  data_.Fill(agent_->layout(), agent_config_, spec_, batch);
  const int N = spec_.n_agents;
  const Index TB = data_.transitions(), BN = static_cast<Index>(data_.B) * N;
  tape_.Reset();
  tape_.set_grad_enabled(true);
  auto out = UnrollAgent(*agent_, tape_, data_, ExecutionMode::kDecentralized, &h0_);
  const nn::Matrix<T>& q = out.q.value();
  nn::Var<T> hidden = nn::SliceRows(out.hidden, 0, TB * N);  // h_t, not detached
  nn::Var<T> states = tape_.InputRef(&data_.states_cur);
  OneHot(data_.actions, &taken_onehot_);
  nn::Var<T> q_jt = mixer_->JointQ(tape_, states, hidden, &taken_onehot_);
  nn::Var<T> v = mixer_->V(tape_, states);

  // TD targets: the target joint network on the target agents' GRU states at u'_{t+1}.
  target_tape_.Reset();
  target_tape_.set_grad_enabled(false);
  auto tout = UnrollAgent(*target_agent_, target_tape_, data_, ExecutionMode::kDecentralized, &h0_);
  GreedyActions(config_.double_q ? q : tout.q.value(), data_.avail, BN, TB * N, &next_actions_);
  OneHot(next_actions_, &next_onehot_);
  target_next_ = target_mixer_
                     ->JointQ(target_tape_, target_tape_.InputRef(&data_.states_next),
                              nn::SliceRows(tout.hidden, BN, TB * N), &next_onehot_)
                     .value();
  TdTargets(data_, target_next_, config_.gamma, config_.td_lambda, &y_);
  nn::Var<T> td_loss = nn::MaskedMean(nn::Square(nn::Sub(q_jt, tape_.InputRef(&y_))), data_.mask);

  // L_opt at the agents' greedy joint action u-bar_t, Q_jt held constant.
  GreedyActions(q, data_.avail, 0, TB * N, &greedy_);
  OneHot(greedy_, &greedy_onehot_);
  nn::Var<T> greedy_q_jt = nn::StopGradient(mixer_->JointQ(tape_, states, hidden, &greedy_onehot_));
  nn::Var<T> max_sum = nn::SumCols(ChosenQValues(out.q, 0, greedy_, TB, N));
  nn::Var<T> opt_loss =
      nn::MaskedMean(nn::Square(nn::Add(nn::Sub(max_sum, greedy_q_jt), v)), data_.mask);

  // L_nopt at the taken joint action: only the negative part of the gap counts.
  nn::Var<T> taken_sum = nn::SumCols(TakenQValues(out.q, data_));
  nn::Var<T> gap = nn::Add(nn::Sub(taken_sum, nn::StopGradient(q_jt)), v);
  nopt_active_ = (gap.value().array() < T(0)).template cast<T>();
  nn::Var<T> nopt_loss = nn::MaskedMean(nn::Square(nn::MulConst(gap, nopt_active_)), data_.mask);

  const QtranConfig& c = config_.qtran;
  nn::Var<T> loss = nn::Add(nn::Add(td_loss, nn::Scale(opt_loss, static_cast<T>(c.lambda_opt))),
                            nn::Scale(nopt_loss, static_cast<T>(c.lambda_nopt)));
  nn::ZeroGrad(params_);
  tape_.Backward(loss);

  QtranStats stats;
  stats.loss = static_cast<double>(loss.value()(0, 0));
  stats.td_loss = static_cast<double>(td_loss.value()(0, 0));
  stats.opt_loss = static_cast<double>(opt_loss.value()(0, 0));
  stats.nopt_loss = static_cast<double>(nopt_loss.value()(0, 0));
  stats.grad_norm = nn::GlobalGradNorm(params_);
  const nn::Matrix<T>& qv = q_jt.value();
  stats.td_error_abs = MaskedAverage(nn::Matrix<T>((qv - y_).cwiseAbs()), data_.mask);
  stats.q_taken_mean = MaskedAverage(qv, data_.mask);
  stats.target_mean = MaskedAverage(y_, data_.mask);
  stats.v_mean = MaskedAverage(v.value(), data_.mask);
  stats.train_steps = train_steps_;
  return stats;
}

template <typename T>
QtranStats BasicQtranLearner<T>::Train(const EpisodeBatch& batch, double /*pruning_weight*/) {
  QtranStats stats = ComputeGradients(batch);
  stats.grad_norm = this->StepOptimizer();
  stats.train_steps = train_steps_;
  const double values[] = {stats.loss,      stats.td_loss,      stats.opt_loss,    stats.nopt_loss,
                           stats.grad_norm, stats.q_taken_mean, stats.target_mean, stats.v_mean};
  stats.metrics = NamedValues(kMetricKeys, values);
  return stats;
}

template <typename T>
std::vector<double> BasicQtranLearner<T>::JointQValues(const EpisodeBatch& batch) {
  data_.Fill(agent_->layout(), agent_config_, spec_, batch);
  const int B = data_.B, Tm = data_.max_t, N = spec_.n_agents;
  tape_.Reset();
  tape_.set_grad_enabled(false);
  auto out = UnrollAgent(*agent_, tape_, data_, ExecutionMode::kDecentralized, &h0_);
  OneHot(data_.actions, &taken_onehot_);
  const nn::Matrix<T> q_jt =
      mixer_
          ->JointQ(tape_, tape_.InputRef(&data_.states_cur),
                   nn::SliceRows(out.hidden, 0, data_.transitions() * N), &taken_onehot_)
          .value();
  tape_.set_grad_enabled(true);
  return EpisodeMajor(q_jt, B, Tm);
}

template class BasicQtranLearner<float>;
template class BasicQtranLearner<double>;

}  // namespace cadp
