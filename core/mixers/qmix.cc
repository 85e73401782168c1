#include "core/mixers/qmix.h"

#include "core/nn/ops.h"

namespace cadp {

template <typename T>
QmixMixer<T>::QmixMixer(const MixerConfig& config, int n_agents, int state_size, Rng* rng)
    : n_agents_(n_agents), embed_(config.embed_dim) {
  const nn::Index S = state_size, E = config.embed_dim, N = n_agents;
  // PyMARL's module order: hyper_w_1, hyper_w_final, hyper_b_1, V.
  if (config.hypernet_layers == 1) {
    hyper_w_1_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, E * N}, true, rng);
    hyper_w_final_ = std::make_unique<Sequential<T>>(std::vector<nn::Index>{S, E}, true, rng);
    hyper_w_1_->set_flat(true);
    hyper_w_final_->set_flat(true);
  } else {
    const nn::Index He = config.hypernet_embed;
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
  return {y, nn::Var<T>()};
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

}  // namespace cadp
