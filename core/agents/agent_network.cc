#include "core/agents/agent_network.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/nn/ops.h"
#include "core/util/logging.h"

namespace cadp {

AgentInputLayout MakeAgentInputLayout(const AgentConfig& config, int n_agents, int n_actions,
                                      int obs_size) {
  AgentInputLayout l;
  l.n_agents = n_agents;
  l.n_actions = n_actions;
  l.obs_size = obs_size;
  int width = obs_size;
  if (config.input_last_action) {
    l.last_action_offset = width;
    width += n_actions;
  }
  if (config.input_agent_id) {
    l.agent_id_offset = width;
    width += n_agents;
  }
  l.input_size = width;
  return l;
}

absl::Status ValidateAgentConfig(const AgentConfig& config, int n_agents, int n_actions,
                                 int obs_size) {
  if (n_agents <= 0 || n_actions <= 0 || obs_size < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("agent: bad environment sizes n_agents=", n_agents, " n_actions=", n_actions,
                     " obs_size=", obs_size));
  }
  if (config.kind != AgentKind::kRnn && config.kind != AgentKind::kCadp) {
    return absl::InvalidArgumentError("agent.kind: unknown agent kind");
  }
  if (config.architecture != AgentArchitecture::kPymarl &&
      config.architecture != AgentArchitecture::kMappo) {
    return absl::InvalidArgumentError("agent.architecture: unknown architecture");
  }
  if (!config.recurrent && config.architecture != AgentArchitecture::kMappo) {
    return absl::InvalidArgumentError(
        "agent.recurrent: only the MAPPO architecture has a non-recurrent variant");
  }
  if (!(config.head_gain > 0 && std::isfinite(config.head_gain))) {
    return absl::InvalidArgumentError(
        absl::StrCat("agent.head_gain must be positive and finite, got ", config.head_gain));
  }
  if (config.hidden_dim <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("agent.hidden_dim must be positive, got ", config.hidden_dim));
  }
  if (config.kind == AgentKind::kCadp) {
    if (config.attention_heads <= 0 || config.attention_embed_dim <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("agent.attention_heads and agent.attention_embed_dim must be positive, got ",
                       config.attention_heads, " and ", config.attention_embed_dim));
    }
    if (config.advice_path != AdvicePath::kHead && config.advice_path != AdvicePath::kRecurrent) {
      return absl::InvalidArgumentError("agent.advice_path: unknown advice path");
    }
  }
  if (MakeAgentInputLayout(config, n_agents, n_actions, obs_size).input_size == 0) {
    return absl::InvalidArgumentError("agent: the agent input is empty");
  }
  return absl::OkStatus();
}

template <typename T>
void BuildAgentInputs(const AgentInputLayout& l, const EpisodeBatch& batch, nn::Matrix<T>* x) {
  const int B = batch.batch_size, Tm = batch.max_t, N = l.n_agents, O = l.obs_size;
  CADP_CHECK(batch.n_agents == N && batch.obs_size == O && batch.n_actions == l.n_actions)
      << "BuildAgentInputs: batch sizes differ from the agent's";
  x->setZero(static_cast<nn::Index>(Tm + 1) * B * N, l.input_size);
  for (int t = 0; t <= Tm; ++t) {
    for (int b = 0; b < B; ++b) {
      for (int i = 0; i < N; ++i) {
        T* row = x->data() + ((static_cast<nn::Index>(t) * B + b) * N + i) * l.input_size;
        const float* o = batch.obs.data() + ((static_cast<size_t>(b) * (Tm + 1) + t) * N + i) * O;
        for (int f = 0; f < O; ++f) row[f] = static_cast<T>(o[f]);
        if (l.last_action_offset >= 0 && t > 0) {
          const int a = batch.actions[(static_cast<size_t>(b) * Tm + (t - 1)) * N + i];
          if (a >= 0 && a < l.n_actions) row[l.last_action_offset + a] = T(1);
        }
        if (l.agent_id_offset >= 0) row[l.agent_id_offset + i] = T(1);
      }
    }
  }
}

template <typename T>
void BuildStepInputs(const AgentInputLayout& l, const float* obs, const int32_t* last_actions,
                     int envs, nn::Matrix<T>* x) {
  const int N = l.n_agents, O = l.obs_size;
  x->setZero(static_cast<nn::Index>(envs) * N, l.input_size);
  for (int r = 0; r < envs * N; ++r) {
    T* row = x->data() + static_cast<nn::Index>(r) * l.input_size;
    const float* o = obs + static_cast<size_t>(r) * O;
    for (int f = 0; f < O; ++f) row[f] = static_cast<T>(o[f]);
    if (l.last_action_offset >= 0) {
      const int a = last_actions[r];
      if (a >= 0 && a < l.n_actions) row[l.last_action_offset + a] = T(1);
    }
    if (l.agent_id_offset >= 0) row[l.agent_id_offset + r % N] = T(1);
  }
}

namespace {

// A hidden Linear of on-policy: orthogonal weight with `gain`, zero bias.
template <typename T>
void InitOrthogonalLinear(nn::Linear<T>* l, double gain, Rng* rng) {
  nn::InitOrthogonal(&l->weight(), gain, rng);
  if (l->has_bias()) nn::InitConstant(&l->bias(), T(0));
}

}  // namespace

template <typename T>
MlpBase<T>::MlpBase(nn::Index in, nn::Index hidden, Rng* rng)
    : feature_norm_(in),
      fc1_(in, hidden, true, rng),
      norm1_(hidden),
      fc2_(hidden, hidden, true, rng),
      norm2_(hidden) {
  const double relu_gain = std::sqrt(2.0);  // torch.nn.init.calculate_gain('relu')
  InitOrthogonalLinear(&fc1_, relu_gain, rng);
  InitOrthogonalLinear(&fc2_, relu_gain, rng);
}

template <typename T>
nn::Var<T> MlpBase<T>::Forward(nn::Tape<T>& tape, nn::Var<T> x) {
  nn::Var<T> f = feature_norm_.Forward(tape, x);
  f = norm1_.Forward(tape, fc1_.Forward(tape, f, nn::Activation::kRelu));
  return norm2_.Forward(tape, fc2_.Forward(tape, f, nn::Activation::kRelu));
}

template <typename T>
void MlpBase<T>::AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) {
  feature_norm_.AppendParameters(nn::JoinName(prefix, "feature_norm"), out);
  fc1_.AppendParameters(nn::JoinName(prefix, "mlp.fc1.0"), out);
  norm1_.AppendParameters(nn::JoinName(prefix, "mlp.fc1.2"), out);
  fc2_.AppendParameters(nn::JoinName(prefix, "mlp.fc2.0.0"), out);
  norm2_.AppendParameters(nn::JoinName(prefix, "mlp.fc2.0.2"), out);
}

template <typename T>
void AppendTorchGruParameters(absl::string_view prefix, nn::GRUCell<T>* gru,
                              nn::ParameterList<T>* out) {
  out->push_back({nn::JoinName(prefix, "weight_ih_l0"), &gru->weight_ih()});
  out->push_back({nn::JoinName(prefix, "weight_hh_l0"), &gru->weight_hh()});
  out->push_back({nn::JoinName(prefix, "bias_ih_l0"), &gru->bias_ih()});
  out->push_back({nn::JoinName(prefix, "bias_hh_l0"), &gru->bias_hh()});
}

template <typename T>
void InitOrthogonalGru(nn::GRUCell<T>* gru, Rng* rng) {
  // on-policy's RNNLayer: each of weight_ih and weight_hh orthogonal as a whole, biases 0.
  nn::InitOrthogonal(&gru->weight_ih(), 1.0, rng);
  nn::InitOrthogonal(&gru->weight_hh(), 1.0, rng);
  nn::InitConstant(&gru->bias_ih(), T(0));
  nn::InitConstant(&gru->bias_hh(), T(0));
}

template <typename T>
AgentNetwork<T>::AgentNetwork(const AgentConfig& config, int n_agents, int n_actions, int obs_size,
                              Rng* rng)
    : config_(config), layout_(MakeAgentInputLayout(config, n_agents, n_actions, obs_size)) {
  const nn::Index H = config.hidden_dim, in = layout_.input_size, A = n_actions;
  const nn::Index KE = static_cast<nn::Index>(config.attention_heads) * config.attention_embed_dim;
  // Construction order = the authors' module order, so a seed fixes the same draws per layer.
  if (config.architecture == AgentArchitecture::kMappo) {
    base_ = std::make_unique<MlpBase<T>>(in, H, rng);
    if (config.recurrent) {
      rnn_ = std::make_unique<nn::GRUCell<T>>(H, H, rng);
      InitOrthogonalGru(rnn_.get(), rng);
      rnn_norm_ = std::make_unique<nn::LayerNorm<T>>(H);
    }
    if (config.kind == AgentKind::kCadp) {
      att_ = std::make_unique<nn::MultiHeadSelfAttention<T>>(in, config.attention_heads,
                                                             config.attention_embed_dim, rng);
      fc1_ = std::make_unique<nn::Linear<T>>(KE, H, true, rng);
      fc2_ = std::make_unique<nn::Linear<T>>(2 * H, H, true, rng);
    }
    act_ = std::make_unique<nn::Linear<T>>(H, A, true, rng);
    InitOrthogonalLinear(act_.get(), config.head_gain, rng);
    return;
  }
  fc1_ = std::make_unique<nn::Linear<T>>(in, H, true, rng);
  if (config.kind == AgentKind::kRnn) {
    rnn_ = std::make_unique<nn::GRUCell<T>>(H, H, rng);
    fc2_ = std::make_unique<nn::Linear<T>>(H, A, true, rng);
    return;
  }
  const bool head = config.advice_path == AdvicePath::kHead;
  rnn_ = std::make_unique<nn::GRUCell<T>>(head ? H : 2 * H, H, rng);
  att_ = std::make_unique<nn::MultiHeadSelfAttention<T>>(in, config.attention_heads,
                                                         config.attention_embed_dim, rng);
  fc2_ = std::make_unique<nn::Linear<T>>(KE, H, true, rng);
  if (head) fc_inter_ = std::make_unique<nn::Linear<T>>(2 * H, H, true, rng);
  fc_last0_ = std::make_unique<nn::Linear<T>>(H, H, true, rng);
  fc_last2_ = std::make_unique<nn::Linear<T>>(H, A, true, rng);
}

template <typename T>
typename AgentNetwork<T>::Output AgentNetwork<T>::Forward(nn::Tape<T>& tape, nn::Var<T> x,
                                                          nn::Var<T> h0, nn::Index steps,
                                                          nn::Index envs, ExecutionMode mode,
                                                          const nn::Matrix<T>* key_mask) {
  const nn::Index N = layout_.n_agents;
  CADP_CHECK(x.cols() == layout_.input_size && x.rows() == steps * envs * N)
      << "AgentNetwork::Forward: x [" << x.rows() << "," << x.cols() << "] for " << steps
      << " steps of " << envs << " envs of " << N << " agents with " << layout_.input_size
      << " inputs";
  if (is_mappo()) return ForwardMappo(tape, x, h0, steps, mode, key_mask);
  Output out;
  nn::Var<T> e = fc1_->Forward(tape, x, nn::Activation::kRelu);
  if (config_.kind == AgentKind::kRnn) {
    out.hidden = rnn_->Unroll(tape, e, h0, steps);
    out.q = fc2_->Forward(tape, out.hidden);
    return out;
  }
  nn::Var<T> z;
  if (mode == ExecutionMode::kCentralized) {
    const nn::Matrix<T>* mask = config_.mask_dead_agents ? key_mask : nullptr;
    auto advice = att_->Forward(tape, x, N, mask);
    z = advice.z;
    out.confidence = advice.confidence;
  } else {
    // c = I: each agent's message is its own value vector (the authors' att.values).
    z = att_->tovalues().Forward(tape, x);
  }
  nn::Var<T> m = fc2_->Forward(tape, z, nn::Activation::kRelu);
  nn::Var<T> u;
  if (config_.advice_path == AdvicePath::kHead) {
    out.hidden = rnn_->Unroll(tape, e, h0, steps);
    u = fc_inter_->Forward(tape, nn::ConcatCols<T>({out.hidden, m}), nn::Activation::kRelu);
  } else {
    out.hidden = rnn_->Unroll(tape, nn::ConcatCols<T>({e, m}), h0, steps);
    u = out.hidden;
  }
  out.q = fc_last2_->Forward(tape, fc_last0_->Forward(tape, u, nn::Activation::kRelu));
  return out;
}

template <typename T>
typename AgentNetwork<T>::Output AgentNetwork<T>::ForwardMappo(nn::Tape<T>& tape, nn::Var<T> x,
                                                               nn::Var<T> h0, nn::Index steps,
                                                               ExecutionMode mode,
                                                               const nn::Matrix<T>* key_mask) {
  Output out;
  nn::Var<T> f = base_->Forward(tape, x);
  if (rnn_) {
    out.hidden = rnn_->Unroll(tape, f, h0, steps);
    f = rnn_norm_->Forward(tape, out.hidden);
  }
  if (att_) {
    // The advice reads the raw input, before the base's feature norm (the authors' code).
    nn::Var<T> z;
    if (mode == ExecutionMode::kCentralized) {
      const nn::Matrix<T>* mask = config_.mask_dead_agents ? key_mask : nullptr;
      auto advice = att_->Forward(tape, x, layout_.n_agents, mask);
      z = advice.z;
      out.confidence = advice.confidence;
    } else {
      z = att_->tovalues().Forward(tape, x);  // use_att_v: the agent's own values
    }
    nn::Var<T> a = fc1_->Forward(tape, z, nn::Activation::kRelu);
    f = fc2_->Forward(tape, nn::ConcatCols<T>({f, a}));  // no activation, as theirs
  }
  out.q = act_->Forward(tape, f);
  return out;
}

template <typename T>
void AgentNetwork<T>::AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) {
  if (is_mappo()) {
    base_->AppendParameters(nn::JoinName(prefix, "base"), out);
    if (rnn_) {
      AppendTorchGruParameters(nn::JoinName(prefix, "rnn.rnn"), rnn_.get(), out);
      rnn_norm_->AppendParameters(nn::JoinName(prefix, "rnn.norm"), out);
    }
    if (att_) {
      att_->AppendParameters(nn::JoinName(prefix, "att"), out);
      fc1_->AppendParameters(nn::JoinName(prefix, "fc1"), out);
      fc2_->AppendParameters(nn::JoinName(prefix, "fc2"), out);
    }
    act_->AppendParameters(nn::JoinName(prefix, "act.action_out.linear"), out);
    return;
  }
  fc1_->AppendParameters(nn::JoinName(prefix, "fc1"), out);
  rnn_->AppendParameters(nn::JoinName(prefix, "rnn"), out);
  if (att_) att_->AppendParameters(nn::JoinName(prefix, "att"), out);
  fc2_->AppendParameters(nn::JoinName(prefix, "fc2"), out);
  if (fc_inter_) fc_inter_->AppendParameters(nn::JoinName(prefix, "fc_inter.0"), out);
  if (fc_last0_) fc_last0_->AppendParameters(nn::JoinName(prefix, "fc_last.0"), out);
  if (fc_last2_) fc_last2_->AppendParameters(nn::JoinName(prefix, "fc_last.2"), out);
}

template void BuildAgentInputs(const AgentInputLayout&, const EpisodeBatch&, nn::Matrix<float>*);
template void BuildAgentInputs(const AgentInputLayout&, const EpisodeBatch&, nn::Matrix<double>*);
template void BuildStepInputs(const AgentInputLayout&, const float*, const int32_t*, int,
                              nn::Matrix<float>*);
template void BuildStepInputs(const AgentInputLayout&, const float*, const int32_t*, int,
                              nn::Matrix<double>*);
template class MlpBase<float>;
template class MlpBase<double>;
template void AppendTorchGruParameters(absl::string_view, nn::GRUCell<float>*,
                                       nn::ParameterList<float>*);
template void AppendTorchGruParameters(absl::string_view, nn::GRUCell<double>*,
                                       nn::ParameterList<double>*);
template void InitOrthogonalGru(nn::GRUCell<float>*, Rng*);
template void InitOrthogonalGru(nn::GRUCell<double>*, Rng*);
template class AgentNetwork<float>;
template class AgentNetwork<double>;

}  // namespace cadp
