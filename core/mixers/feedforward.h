// FeedForwardMixer: Weighted QMIX's unrestricted central mixer Q-hat* (Rashid et al., 2020;
// oxwhirl/wqmix's QMixerCentralFF, central_mixer "ff"), on the tape:
//   Q-hat*(s, u) = net([s; q_1(u_1); ...; q_N(u_N)]) + V(s),
//   net = Linear(S + N, E)-ReLU-Linear(E, E)-ReLU-Linear(E, E)-ReLU-Linear(E, 1),
//   V = Linear(S, E)-ReLU-Linear(E, 1),
// with E = central_embed_dim (256 in wqmix's configs). No absolute values and no hypernetworks:
// it can represent any joint value, which is what the weighted QMIX projection is fitted
// towards. One utility per agent (wqmix's central_action_embed = 1).
//
// It is not in the mixer registry: mixer.name picks the monotonic Q_tot mixer of a run, while this
// one is built by the max_q_learner (core/learners/max_q_learner.h) beside it, from
// learner.wqmix.central_embed_dim. Parameter names are the PyTorch module's: net.0.weight, ...,
// net.6.bias, V.0.weight, V.2.bias.
//
// Not thread-safe: a learner owns its mixers.
//
// Example:
//   FeedForwardMixer<double> central(/*embed_dim=*/256, spec, &rng);
//   auto out = central.Forward(tape, {.agent_qs = utilities, .states = tape.InputRef(&states)});
//   // out.q_tot [R, 1]
#ifndef CADP_CORE_MIXERS_FEEDFORWARD_H_
#define CADP_CORE_MIXERS_FEEDFORWARD_H_

#include <memory>

#include "core/mixers/mixer.h"

namespace cadp {

template <typename T>
class FeedForwardMixer : public Mixer<T> {
 public:
  FeedForwardMixer(int embed_dim, const EnvironmentSpec& spec, Rng* rng);
  MixerOutput<T> Forward(nn::Tape<T>& tape, const MixerInput<T>& input) override;
  // net, V (the module's order).
  void AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) override;

  // For memory estimates, without building it.
  static double ParameterCount(int embed_dim, const EnvironmentSpec& spec);

 private:
  std::unique_ptr<Sequential<T>> net_, v_;
};

extern template class FeedForwardMixer<float>;
extern template class FeedForwardMixer<double>;

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_FEEDFORWARD_H_
