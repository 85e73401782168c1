#include "core/mixers/qplex.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/mixers/registry.h"
#include "core/nn/ops.h"
#include "core/util/logging.h"

namespace cadp {

template <typename T>
typename QplexMixer<T>::Options QplexMixer<T>::ReadOptions(const MixerParams& p) {
  const auto i = [&](const char* name) { return static_cast<int>(p.Int(name)); };
  return {.qatten = p.Choice("weights") == "qatten",
          .embed_dim = i("embed_dim"),
          .attention_heads = i("attention_heads"),
          .attention_embed = i("attention_embed"),
          .adv_hypernet_layers = i("adv_hypernet_layers"),
          .adv_hypernet_embed = i("adv_hypernet_embed"),
          .num_kernel = i("num_kernel"),
          .weighted_head = p.Bool("weighted_head"),
          .state_bias = p.Bool("state_bias"),
          .attend_reg_coef = p.Double("attend_reg_coef")};
}

template <typename T>
QplexMixer<T>::QplexMixer(const MixerParams& params, const EnvironmentSpec& spec, Rng* rng)
    : opt_(ReadOptions(params)),
      n_agents_(spec.n_agents),
      n_actions_(spec.n_actions),
      state_size_(spec.state_size),
      unit_dim_(spec.unit_dim) {
  const nn::Index S = state_size_, N = n_agents_, E = opt_.embed_dim;
  const nn::Index He = opt_.attention_embed;
  if (opt_.qatten) {
    for (int h = 0; h < opt_.attention_heads; ++h) {
      selector_extractors_.push_back(
          std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, He, E}, false, rng));
      key_extractors_.push_back(std::make_unique<nn::Linear<T>>(unit_dim_, E, false, rng));
    }
    if (opt_.weighted_head) {
      hyper_w_head_ = std::make_unique<Sequential<T>>(
          std::vector<nn::Index>{S, He, opt_.attention_heads}, true, rng);
    }
    v_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, E, 1}, true, rng);
  } else {
    hyper_w_final_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, He, N}, true, rng);
    v_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, He, N}, true, rng);
  }
  const nn::Index Ae = opt_.adv_hypernet_embed;
  const nn::Index SA = S + N * static_cast<nn::Index>(n_actions_);
  auto sizes = [&](nn::Index in, nn::Index out) {
    std::vector<nn::Index> s{in};
    for (int l = 1; l < opt_.adv_hypernet_layers; ++l) s.push_back(Ae);
    s.push_back(out);
    return s;
  };
  for (int k = 0; k < opt_.num_kernel; ++k) {
    si_key_.push_back(std::make_unique<Sequential<T>>(sizes(S, 1), true, rng));
    si_agents_.push_back(std::make_unique<Sequential<T>>(sizes(S, N), true, rng));
    si_action_.push_back(std::make_unique<Sequential<T>>(sizes(SA, N), true, rng));
    for (auto* seq : {si_key_.back().get(), si_agents_.back().get(), si_action_.back().get()}) {
      seq->set_flat(true);  // single Linears when adv_hypernet_layers == 1
    }
  }
}

template <typename T>
std::pair<nn::Var<T>, nn::Var<T>> QplexMixer<T>::Weights(nn::Tape<T>& tape, nn::Var<T> s,
                                                         nn::Var<T>* reg) {
  const nn::Index R = s.rows(), N = n_agents_, U = unit_dim_;
  if (!opt_.qatten) {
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
  const T scale = T(1) / std::sqrt(static_cast<T>(opt_.embed_dim));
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
  *reg = nn::Scale(*reg, static_cast<T>(opt_.attend_reg_coef));
  w = nn::AddScalar(w, T(1e-10));
  nn::Var<T> v = nn::Scale(v_->Forward(tape, s), T(1) / static_cast<T>(N));
  if (!opt_.state_bias) v = nn::Scale(v, T(0));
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
  nn::Var<T> attend_reg;
  auto [w, v] = Weights(tape, in.states, &attend_reg);
  if (attend_reg.valid()) out.losses.push_back({"attend_reg", attend_reg});
  const bool weighted =
      opt_.qatten || opt_.weighted_head;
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
  if (opt_.qatten) {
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

// Defaults as the CADP authors' QPLEX_CADP.yaml (mixer dmaq_qatten). The QPLEX paper's general
// configuration (its qplex.yaml, used by the matrix-game test) is weights general,
// adv_hypernet_layers 3, num_kernel 10, weighted_head true.
CADP_REGISTER_MIXER(qplex, MixerType{
    .name = "qplex",
    .description = "QPLEX: duplex dueling mixing (DMAQ) with Qatten or general per-agent weights",
    .fields =
        {
            MixerFieldSpec::Int("embed_dim", 32, 1, 4096, "mixing embedding size", {"embed_dim"}),
            MixerFieldSpec::Choice("weights", "QPLEX_WEIGHTS_", {"qatten", "general"}, "qatten",
                                   "per-agent weights: qatten (the CADP authors' dmaq_qatten) or "
                                   "general (the QPLEX paper's DMAQer)",
                                   {"qplex_weights"}),
            MixerFieldSpec::Int("attention_heads", 4, 1, 64, "Qatten heads",
                                {"qplex_attention_heads"}),
            MixerFieldSpec::Int("attention_embed", 64, 1, 4096,
                                "hidden width of the Qatten selectors and hyper_w_head",
                                {"qplex_attention_embed"}),
            MixerFieldSpec::Int("adv_hypernet_layers", 1, 1, 3,
                                "layers of each DMAQ_SI_Weight extractor",
                                {"qplex_adv_hypernet_layers"}),
            MixerFieldSpec::Int("adv_hypernet_embed", 64, 1, 4096,
                                "width of the DMAQ_SI_Weight extractors",
                                {"qplex_adv_hypernet_embed"}),
            MixerFieldSpec::Int("num_kernel", 4, 1, 64, "lambda kernels", {"qplex_num_kernel"}),
            MixerFieldSpec::Bool("weighted_head", false,
                                 "Qatten: |hyper_w_head(s)| weights the heads; general: "
                                 "Q_i' = w_i Q_i + v_i (else Q_i)",
                                 {"qplex_weighted_head"}),
            MixerFieldSpec::Bool("state_bias", true, "Qatten: include V(s)",
                                 {"qplex_state_bias"}),
            MixerFieldSpec::Double("attend_reg_coef", 0.001,
                                   "Qatten: coefficient of the attention-logit regularizer "
                                   "(the loss term attend_reg)",
                                   {"qplex_attend_reg_coef"}),
        },
    .validate = [](const MixerParams& p, const EnvironmentSpec& spec) -> absl::Status {
      if (spec.state_size <= 0) return absl::InvalidArgumentError("QPLEX needs a state");
      if (p.Choice("weights") == "qatten" &&
          (spec.unit_dim <= 0 || spec.unit_dim * spec.n_agents > spec.state_size)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "QPLEX (Qatten weights) needs the environment's unit_dim (got ", spec.unit_dim,
            " with ", spec.n_agents, " agents and state size ", spec.state_size, ")"));
      }
      return absl::OkStatus();
    },
    .make_float = MakeMixerOf<QplexMixer, float>,
    .make_double = MakeMixerOf<QplexMixer, double>,
    .parameter_count = [](const MixerParams& p, const EnvironmentSpec& spec) -> double {
      const double S = spec.state_size, N = spec.n_agents, E = p.Int("embed_dim");
      const double He = p.Int("attention_embed"), heads = p.Int("attention_heads");
      const double Ae = p.Int("adv_hypernet_embed"), U = spec.unit_dim;
      double n = 0;
      if (p.Choice("weights") == "qatten") {
        n += heads * (SequentialParameterCount({S, He, E}, false) + U * E);
        if (p.Bool("weighted_head")) n += SequentialParameterCount({S, He, heads});
        n += SequentialParameterCount({S, E, 1});
      } else {
        n += 2 * SequentialParameterCount({S, He, N});
      }
      const auto sizes = [&](double in, double out) {
        std::vector<double> s{in};
        for (int64_t l = 1; l < p.Int("adv_hypernet_layers"); ++l) s.push_back(Ae);
        s.push_back(out);
        return s;
      };
      const double SA = S + N * spec.n_actions;
      return n + p.Int("num_kernel") * (SequentialParameterCount(sizes(S, 1)) +
                                        SequentialParameterCount(sizes(S, N)) +
                                        SequentialParameterCount(sizes(SA, N)));
    },
    // Per row: the weights' hidden layers and the lambda kernels' outputs.
    .activations_per_row = [](const MixerParams& p, const EnvironmentSpec& spec) -> double {
      const double embed = std::max(p.Int("embed_dim"), p.Int("attention_embed"));
      return (spec.n_agents + 3) * embed + p.Int("num_kernel") * spec.n_agents * 4 +
             spec.state_size;
    },
})

}  // namespace cadp
