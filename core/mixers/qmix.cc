#include "core/mixers/qmix.h"

#include "core/mixers/registry.h"
#include "core/nn/ops.h"

namespace cadp {

template <typename T>
QmixMixer<T>::QmixMixer(const MixerParams& params, const EnvironmentSpec& spec, Rng* rng)
    : n_agents_(spec.n_agents), embed_(static_cast<int>(params.Int("embed_dim"))) {
  const nn::Index S = spec.state_size, E = embed_, N = n_agents_;
  // PyMARL's module order: hyper_w_1, hyper_w_final, hyper_b_1, V.
  if (params.Int("hypernet_layers") == 1) {
    hyper_w_1_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, E * N}, true, rng);
    hyper_w_final_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, E}, true, rng);
    hyper_w_1_->set_flat(true);
    hyper_w_final_->set_flat(true);
  } else {
    const nn::Index He = params.Int("hypernet_embed");
    hyper_w_1_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, He, E * N}, true, rng);
    hyper_w_final_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, He, E}, true, rng);
  }
  hyper_b_1_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, E}, true, rng);
  hyper_b_1_->set_flat(true);
  v_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, E, 1}, true, rng);
}

template <typename T>
MixerOutput<T> QmixMixer<T>::Forward(nn::Tape<T>& tape, const MixerInput<T>& in) {
  const nn::Index R = in.agent_qs.rows(), N = n_agents_, E = embed_;
  nn::Var<T> s = in.states;
  // W1 [R, N*E] viewed as R blocks of [N, E] (PyTorch's view(-1, n_agents, embed_dim)).
  nn::Var<T> w1 = nn::Reshape(nn::Abs(hyper_w_1_->Forward(tape, s)), R * N, E);
  nn::Var<T> b1 = hyper_b_1_->Forward(tape, s);
  nn::Var<T> hidden = nn::Elu(nn::Add(nn::BatchMatMul(in.agent_qs, w1, R), b1));
  nn::Var<T> w_final = nn::Abs(hyper_w_final_->Forward(tape, s));
  nn::Var<T> y = nn::Add(nn::SumCols(nn::Mul(hidden, w_final)), v_->Forward(tape, s));
  return {y, {}};
}

template <typename T>
void QmixMixer<T>::AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) {
  hyper_w_1_->AppendParameters(nn::JoinName(prefix, "hyper_w_1"), out);
  hyper_w_final_->AppendParameters(nn::JoinName(prefix, "hyper_w_final"), out);
  hyper_b_1_->AppendParameters(nn::JoinName(prefix, "hyper_b_1"), out);
  v_->AppendParameters(nn::JoinName(prefix, "V"), out);
}

template class QmixMixer<float>;
template class QmixMixer<double>;

CADP_REGISTER_MIXER(qmix, MixerType{
    .name = "qmix",
    .description = "QMIX: monotonic mixing by hypernetworks of the state (PyMARL's QMixer)",
    .fields =
        {
            MixerFieldSpec::Int("embed_dim", 32, 1, 4096, "mixing embedding size", {"embed_dim"}),
            MixerFieldSpec::Int("hypernet_layers", 1, 1, 2,
                                "1: single-layer hypernetworks (PyMARL); 2: two layers (PyMARL2)",
                                {"hypernet_layers"}),
            MixerFieldSpec::Int("hypernet_embed", 64, 1, 4096,
                                "hidden size of two-layer hypernetworks", {"hypernet_embed"}),
        },
    .validate = [](const MixerParams&, const EnvironmentSpec& spec) -> absl::Status {
      if (spec.state_size <= 0) return absl::InvalidArgumentError("QMIX needs a state");
      return absl::OkStatus();
    },
    .make_float = MakeMixerOf<QmixMixer, float>,
    .make_double = MakeMixerOf<QmixMixer, double>,
    .parameter_count = [](const MixerParams& p, const EnvironmentSpec& spec) -> double {
      const double S = spec.state_size, E = p.Int("embed_dim"), N = spec.n_agents;
      const double He = p.Int("hypernet_embed");
      const bool two = p.Int("hypernet_layers") == 2;
      return SequentialParameterCount(two ? std::vector<double>{S, He, E * N}
                                          : std::vector<double>{S, E * N}) +
             SequentialParameterCount(two ? std::vector<double>{S, He, E}
                                          : std::vector<double>{S, E}) +
             SequentialParameterCount({S, E}) + SequentialParameterCount({S, E, 1});
    },
    // Per row: W1 [N, E] (and its hidden layer), b1, the hidden [E], W2 and V's hidden.
    .activations_per_row = [](const MixerParams& p, const EnvironmentSpec& spec) -> double {
      return (spec.n_agents + 3) * p.Int("embed_dim") * (p.Int("hypernet_layers") == 2 ? 2 : 1) +
             spec.state_size;
    },
})

}  // namespace cadp
