#include "core/mixers/mixer.h"

#include "absl/strings/str_cat.h"
#include <type_traits>

#include "core/nn/ops.h"
#include "core/util/status_macros.h"

namespace cadp {

template <typename T>
Sequential<T>::Sequential(const std::vector<nn::Index>& sizes, bool last_bias, Rng* rng) {
  for (size_t k = 0; k + 1 < sizes.size(); ++k) {
    const bool bias = k + 2 < sizes.size() || last_bias;
    layers_.push_back(std::make_unique<nn::Linear<T>>(sizes[k], sizes[k + 1], bias, rng));
  }
}

template <typename T>
nn::Var<T> Sequential<T>::Forward(nn::Tape<T>& tape, nn::Var<T> x) {
  for (size_t k = 0; k < layers_.size(); ++k) {
    const bool hidden = k + 1 < layers_.size();
    x = layers_[k]->Forward(tape, x, hidden ? nn::Activation::kRelu : nn::Activation::kNone);
  }
  return x;
}

template <typename T>
void Sequential<T>::AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) {
  if (flat_ && layers_.size() == 1) {
    layers_[0]->AppendParameters(prefix, out);
    return;
  }
  for (size_t k = 0; k < layers_.size(); ++k) {
    layers_[k]->AppendParameters(nn::JoinName(prefix, absl::StrCat(2 * k)), out);
  }
}

template <typename T>
absl::StatusOr<std::unique_ptr<Mixer<T>>> MakeMixer(const MixerConfig& config,
                                                    const EnvironmentSpec& spec, Rng* rng) {
  RETURN_IF_ERROR(ValidateMixerConfig(config, spec));
  ASSIGN_OR_RETURN(const MixerParams params, ResolveMixerParams(config));
  const MixerType& type = *FindMixerType(config.name);
  if constexpr (std::is_same_v<T, float>) {
    if (!type.make_float) return std::unique_ptr<Mixer<T>>();
    return type.make_float(params, spec, rng);
  } else {
    if (!type.make_double) return std::unique_ptr<Mixer<T>>();
    return type.make_double(params, spec, rng);
  }
}

template class Sequential<float>;
template class Sequential<double>;
template absl::StatusOr<std::unique_ptr<Mixer<float>>> MakeMixer(const MixerConfig&,
                                                                 const EnvironmentSpec&, Rng*);
template absl::StatusOr<std::unique_ptr<Mixer<double>>> MakeMixer(const MixerConfig&,
                                                                  const EnvironmentSpec&, Rng*);

}  // namespace cadp
