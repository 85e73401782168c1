#include "core/mixers/qplex.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/nn/ops.h"
#include "core/util/logging.h"

namespace cadp {

template <typename T>
QplexMixer<T>::QplexMixer(const MixerConfig& config, const EnvironmentSpec& spec, Rng* rng)
    : config_(config),
      n_agents_(spec.n_agents),
      n_actions_(spec.n_actions),
      state_size_(spec.state_size),
      unit_dim_(spec.unit_dim) {
  const nn::Index S = state_size_, N = n_agents_, E = config.embed_dim;
  const nn::Index He = config.qplex_attention_embed;
  if (config.qplex_weights == QplexWeights::kQatten) {
    for (int h = 0; h < config.qplex_attention_heads; ++h) {
      selector_extractors_.push_back(
          std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, He, E}, false, rng));
      key_extractors_.push_back(std::make_unique<nn::Linear<T>>(unit_dim_, E, false, rng));
    }
    if (config.qplex_weighted_head) {
      hyper_w_head_ = std::make_unique<Sequential<T>>(
          std::vector<nn::Index>{S, He, config.qplex_attention_heads}, true, rng);
    }
    v_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, E, 1}, true, rng);
  } else {
    hyper_w_final_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, He, N}, true, rng);
    v_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, He, N}, true, rng);
  }
  const nn::Index Ae = config.qplex_adv_hypernet_embed;
  const nn::Index SA = S + N * static_cast<nn::Index>(n_actions_);
  auto sizes = [&](nn::Index in, nn::Index out) {
    std::vector<nn::Index> s{in};
    for (int l = 1; l < config.qplex_adv_hypernet_layers; ++l) s.push_back(Ae);
    s.push_back(out);
    return s;
  };
  for (int k = 0; k < config.qplex_num_kernel; ++k) {
    si_key_.push_back(std::make_unique<Sequential<T>>(sizes(S, 1), true, rng));
    si_agents_.push_back(std::make_unique<Sequential<T>>(sizes(S, N), true, rng));
    si_action_.push_back(std::make_unique<Sequential<T>>(sizes(SA, N), true, rng));
    for (auto* seq : {si_key_.back().get(), si_agents_.back().get(), si_action_.back().get()}) {
      seq->set_flat(true);  // single Linears when qplex_adv_hypernet_layers == 1
    }
  }
}

template <typename T>
std::pair<nn::Var<T>, nn::Var<T>> QplexMixer<T>::Weights(nn::Tape<T>& tape, nn::Var<T> s,
                                                         nn::Var<T>* reg) {
  const nn::Index R = s.rows(), N = n_agents_, U = unit_dim_;
  if (config_.qplex_weights == QplexWeights::kGeneral) {
    nn::Var<T> w = nn::AddScalar(nn::Abs(hyper_w_final_->Forward(tape, s)), T(1e-10));
    return {w, v_->Forward(tape, s)};
  }
  // Agent i's unit features u_i = s[i*U, (i+1)*U), laid out per row as [U, N] (u^T), so that
  // logit_i = sel . (W_key u_i) = (sel W_key) . u_i is one small product per row.
  const nn::Matrix<T>& sv = s.value();
  unit_t_.resize(R * U, N);
  for (nn::Index r = 0; r < R; ++r) {
    for (nn::Index i = 0; i < N; ++i) {
      for (nn::Index d = 0; d < U; ++d) unit_t_(r * U + d, i) = sv(r, i * U + d);
    }
  }
  nn::Var<T> ut = tape.InputRef(&unit_t_);
  const T scale = T(1) / std::sqrt(static_cast<T>(config_.embed_dim));
  nn::Var<T> w_head;
  if (hyper_w_head_) w_head = nn::Abs(hyper_w_head_->Forward(tape, s));
  nn::Var<T> w;
  for (size_t h = 0; h < key_extractors_.size(); ++h) {
    nn::Var<T> sel = selector_extractors_[h]->Forward(tape, s);                    // [R, E]
    nn::Var<T> proj = nn::MatMul(sel, tape.Param(&key_extractors_[h]->weight()));  // [R, U]
    nn::Var<T> logits = nn::BatchMatMul(proj, ut, R);                              // [R, N]
    nn::Var<T> attend = nn::Softmax(nn::Scale(logits, scale));
    if (w_head.valid()) {
      attend = nn::Mul(attend, nn::SliceCols(w_head, static_cast<nn::Index>(h), 1));
    }
    w = w.valid() ? nn::Add(w, attend) : attend;
    nn::Var<T> r = nn::Mean(nn::Square(logits));
    *reg = reg->valid() ? nn::Add(*reg, r) : r;
  }
  *reg = nn::Scale(*reg, static_cast<T>(config_.qplex_attend_reg_coef));
  w = nn::AddScalar(w, T(1e-10));
  nn::Var<T> v = nn::Scale(v_->Forward(tape, s), T(1) / static_cast<T>(N));
  if (!config_.qplex_state_bias) v = nn::Scale(v, T(0));
  return {w, v};
}

template <typename T>
nn::Var<T> QplexMixer<T>::Lambda(nn::Tape<T>& tape, nn::Var<T> s,
                                 const nn::Matrix<T>& actions_onehot) {
  const nn::Index R = s.rows();
  state_action_.resize(R, state_size_ + actions_onehot.cols());
  state_action_.leftCols(state_size_) = s.value();
  state_action_.rightCols(actions_onehot.cols()) = actions_onehot;
  nn::Var<T> sa = tape.InputRef(&state_action_);
  nn::Var<T> total;
  for (size_t k = 0; k < si_key_.size(); ++k) {
    nn::Var<T> key = nn::AddScalar(nn::Abs(si_key_[k]->Forward(tape, s)), T(1e-10));  // [R, 1]
    nn::Var<T> agents = nn::Sigmoid(si_agents_[k]->Forward(tape, s));
    nn::Var<T> action = nn::Sigmoid(si_action_[k]->Forward(tape, sa));
    nn::Var<T> weights = nn::Mul(nn::Mul(agents, action), key);
    total = total.valid() ? nn::Add(total, weights) : weights;
  }
  return total;
}

template <typename T>
MixerOutput<T> QplexMixer<T>::Forward(nn::Tape<T>& tape, const MixerInput<T>& in) {
  CADP_CHECK(in.actions_onehot != nullptr && in.max_agent_qs != nullptr)
      << "QPLEX needs the joint action and max_a Q_i";
  const nn::Index R = in.agent_qs.rows(), N = n_agents_;
  CADP_CHECK(in.actions_onehot->rows() == R && in.actions_onehot->cols() == N * n_actions_ &&
             in.max_agent_qs->rows() == R && in.max_agent_qs->cols() == N)
      << "QPLEX: actions_onehot / max_agent_qs shapes";
  MixerOutput<T> out;
  auto [w, v] = Weights(tape, in.states, &out.regularizer);
  const bool weighted =
      config_.qplex_weights == QplexWeights::kQatten || config_.qplex_weighted_head;
  nn::Var<T> q = weighted ? nn::Add(nn::Mul(w, in.agent_qs), v) : in.agent_qs;
  nn::Var<T> v_tot = nn::SumCols(q);
  // stop_grad(Q_i' - maxQ_i'), with maxQ_i' = w max_a Q_i + v on the same values.
  const nn::Matrix<T>& qv = q.value();
  adv_q_.resize(R, N);
  if (weighted) {
    const nn::Matrix<T>& wv = w.value();
    const nn::Matrix<T>& vv = v.value();
    for (nn::Index r = 0; r < R; ++r) {
      for (nn::Index i = 0; i < N; ++i) {
        const T vi = vv.cols() == 1 ? vv(r, 0) : vv(r, i);
        adv_q_(r, i) = qv(r, i) - (wv(r, i) * (*in.max_agent_qs)(r, i) + vi);
      }
    }
  } else {
    adv_q_ = qv - *in.max_agent_qs;
  }
  nn::Var<T> lambda = Lambda(tape, in.states, *in.actions_onehot);
  nn::Var<T> a_tot = nn::SumCols(nn::MulConst(nn::AddScalar(lambda, T(-1)), adv_q_));
  out.q_tot = nn::Add(v_tot, a_tot);
  return out;
}

template <typename T>
void QplexMixer<T>::AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) {
  if (config_.qplex_weights == QplexWeights::kQatten) {
    const std::string att = nn::JoinName(prefix, "attention_weight");
    for (size_t h = 0; h < key_extractors_.size(); ++h) {
      key_extractors_[h]->AppendParameters(absl::StrCat(att, ".key_extractors.", h), out);
    }
    for (size_t h = 0; h < selector_extractors_.size(); ++h) {
      selector_extractors_[h]->AppendParameters(absl::StrCat(att, ".selector_extractors.", h), out);
    }
    if (hyper_w_head_) hyper_w_head_->AppendParameters(absl::StrCat(att, ".hyper_w_head"), out);
    v_->AppendParameters(absl::StrCat(att, ".V"), out);
  } else {
    hyper_w_final_->AppendParameters(nn::JoinName(prefix, "hyper_w_final"), out);
    v_->AppendParameters(nn::JoinName(prefix, "V"), out);
  }
  const std::string si = nn::JoinName(prefix, "si_weight");
  for (size_t k = 0; k < si_key_.size(); ++k) {
    si_key_[k]->AppendParameters(absl::StrCat(si, ".key_extractors.", k), out);
  }
  for (size_t k = 0; k < si_agents_.size(); ++k) {
    si_agents_[k]->AppendParameters(absl::StrCat(si, ".agents_extractors.", k), out);
  }
  for (size_t k = 0; k < si_action_.size(); ++k) {
    si_action_[k]->AppendParameters(absl::StrCat(si, ".action_extractors.", k), out);
  }
}

template class QplexMixer<float>;
template class QplexMixer<double>;

}  // namespace cadp
