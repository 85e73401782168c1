#include "core/agents/critic_network.h"

#include "core/util/logging.h"

namespace cadp {

template <typename T>
CriticNetwork<T>::CriticNetwork(int input_size, int hidden_dim, bool recurrent, Rng* rng)
    : input_size_(input_size),
      hidden_dim_(hidden_dim),
      base_(input_size, hidden_dim, rng),
      rnn_(recurrent ? std::make_unique<nn::GRUCell<T>>(hidden_dim, hidden_dim, rng) : nullptr),
      rnn_norm_(recurrent ? std::make_unique<nn::LayerNorm<T>>(hidden_dim) : nullptr),
      v_out_(hidden_dim, 1, true, rng) {
  if (rnn_) InitOrthogonalGru(rnn_.get(), rng);
  nn::InitOrthogonal(&v_out_.weight(), 1.0, rng);
  nn::InitConstant(&v_out_.bias(), T(0));
}

template <typename T>
typename CriticNetwork<T>::Output CriticNetwork<T>::Forward(nn::Tape<T>& tape, nn::Var<T> x,
                                                            nn::Var<T> h0, nn::Index steps) {
  CADP_CHECK(x.cols() == input_size_ && steps > 0 && x.rows() % steps == 0)
      << "CriticNetwork::Forward: x [" << x.rows() << "," << x.cols() << "] for " << steps
      << " steps of " << input_size_ << " inputs";
  Output out;
  nn::Var<T> f = base_.Forward(tape, x);
  if (rnn_) {
    out.hidden = rnn_->Unroll(tape, f, h0, steps);
    f = rnn_norm_->Forward(tape, out.hidden);
  }
  out.value = v_out_.Forward(tape, f);
  return out;
}

template <typename T>
void CriticNetwork<T>::AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) {
  base_.AppendParameters(nn::JoinName(prefix, "base"), out);
  if (rnn_) {
    AppendTorchGruParameters(nn::JoinName(prefix, "rnn.rnn"), rnn_.get(), out);
    rnn_norm_->AppendParameters(nn::JoinName(prefix, "rnn.norm"), out);
  }
  v_out_.AppendParameters(nn::JoinName(prefix, "v_out"), out);
}

template class CriticNetwork<float>;
template class CriticNetwork<double>;

}  // namespace cadp
