// QmixMixer: monotonic mixing by hypernetworks of the state (Rashid et al., 2018), as PyMARL's
// QMixer (cadp-reference section 4.1):
//   W1 = |hyper_w_1(s)| [N, E], b1 = hyper_b_1(s) [E], hidden = ELU(q^T W1 + b1),
//   W2 = |hyper_w_final(s)| [E, 1], V(s) = V.2 ReLU(V.0 s), Q_tot = hidden W2 + V(s).
// hypernet_layers 1: hyper_w_1 and hyper_w_final are single Linears (PyMARL, the CADP authors);
// 2: Linear(S, hypernet_embed)-ReLU-Linear (PyMARL2's nmix, names hyper_w_1.0 / hyper_w_1.2).
#ifndef CADP_CORE_MIXERS_QMIX_H_
#define CADP_CORE_MIXERS_QMIX_H_

#include <memory>

#include "core/mixers/mixer.h"

namespace cadp {

template <typename T>
class QmixMixer : public Mixer<T> {
 public:
  // Fields embed_dim, hypernet_layers, hypernet_embed (registered in qmix.cc).
  QmixMixer(const MixerParams& params, const EnvironmentSpec& spec, Rng* rng);
  MixerOutput<T> Forward(nn::Tape<T>& tape, const MixerInput<T>& input) override;
  // hyper_w_1, hyper_w_final, hyper_b_1, V (PyMARL's order).
  void AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) override;

 private:
  int n_agents_;
  int embed_;
  std::unique_ptr<Sequential<T>> hyper_w_1_, hyper_w_final_, hyper_b_1_, v_;
};

extern template class QmixMixer<float>;
extern template class QmixMixer<double>;

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_QMIX_H_
