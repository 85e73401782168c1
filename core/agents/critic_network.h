// CriticNetwork: the centralized value network of MAPPO (marlbenchmark/on-policy's R_Critic,
// baselines-vd-pg 1.3), shared by all agents like the actor, on the nn::Tape:
//   f = MlpBase(x)                      (feature LayerNorm, two Linear-ReLU-LayerNorm blocks)
//   h = GRU(f, h); f = LN(h)            (recurrent only; h is carried raw)
//   v = v_out f                         (in ValueNorm's normalised units)
// x is a row of core/agents/critic_inputs.h per (step, environment, agent), time-major as the
// actor's rows. Orthogonal init as on-policy (sqrt(2) on the base, 1 on the GRU and v_out, zero
// biases). CADP leaves the critic unchanged (cadp-reference 4.4). Names: base.*, rnn.rnn.*,
// rnn.norm.*, v_out.* (R_Critic's state_dict). Not thread-safe (a learner owns it).
//
// Example:
//   CriticNetwork<double> critic(input_size, /*hidden=*/64, /*recurrent=*/true, &rng);
//   auto out = critic.Forward(tape, tape.InputRef(&x), tape.Input(h0), steps);
//   // out.value [steps*R, 1], out.hidden [steps*R, 64]
#ifndef CADP_CORE_AGENTS_CRITIC_NETWORK_H_
#define CADP_CORE_AGENTS_CRITIC_NETWORK_H_

#include <memory>

#include "core/agents/agent_network.h"
#include "core/nn/layers.h"
#include "core/nn/tape.h"
#include "core/util/rng.h"

namespace cadp {

template <typename T>
class CriticNetwork : public nn::Module<T> {
 public:
  struct Output {
    nn::Var<T> value;   // [steps*R, 1]
    nn::Var<T> hidden;  // [steps*R, H] (recurrent only; invalid otherwise)
  };

  CriticNetwork(int input_size, int hidden_dim, bool recurrent, Rng* rng);
  CriticNetwork(const CriticNetwork&) = delete;
  CriticNetwork& operator=(const CriticNetwork&) = delete;

  // x [steps*R, input_size] time-major, h0 [R, H] (ignored when not recurrent).
  Output Forward(nn::Tape<T>& tape, nn::Var<T> x, nn::Var<T> h0, nn::Index steps);

  int input_size() const { return input_size_; }
  int hidden_size() const { return hidden_dim_; }
  bool recurrent() const { return rnn_ != nullptr; }
  void AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) override;

 private:
  int input_size_, hidden_dim_;
  MlpBase<T> base_;
  std::unique_ptr<nn::GRUCell<T>> rnn_;
  std::unique_ptr<nn::LayerNorm<T>> rnn_norm_;
  nn::Linear<T> v_out_;
};

extern template class CriticNetwork<float>;
extern template class CriticNetwork<double>;

}  // namespace cadp

#endif  // CADP_CORE_AGENTS_CRITIC_NETWORK_H_
