// VdnMixer: Q_tot = sum_i Q_i (Sunehag et al., 2018); no parameters, ignores the state.
#ifndef CADP_CORE_MIXERS_VDN_H_
#define CADP_CORE_MIXERS_VDN_H_

#include "core/mixers/mixer.h"
#include "core/nn/ops.h"

namespace cadp {

template <typename T>
class VdnMixer : public Mixer<T> {
 public:
  VdnMixer() = default;
  VdnMixer(const MixerParams&, const EnvironmentSpec&, Rng*) {}
  MixerOutput<T> Forward(nn::Tape<T>&, const MixerInput<T>& input) override {
    return {nn::SumCols(input.agent_qs), {}};
  }
  void AppendParameters(absl::string_view, nn::ParameterList<T>*) override {}
};

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_VDN_H_
