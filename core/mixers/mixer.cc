#include "core/mixers/mixer.h"

#include "absl/strings/str_cat.h"
#include "core/mixers/qmix.h"
#include "core/mixers/qplex.h"
#include "core/mixers/vdn.h"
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

absl::Status ValidateMixerConfig(const MixerConfig& c, const EnvironmentSpec& spec) {
  switch (c.kind) {
    case MixerKind::kNone:
    case MixerKind::kVdn:
      return absl::OkStatus();
    case MixerKind::kQmix:
      if (c.embed_dim <= 0) return absl::InvalidArgumentError("mixer.embed_dim must be positive");
      if (c.hypernet_layers != 1 && c.hypernet_layers != 2) {
        return absl::InvalidArgumentError(
            absl::StrCat("mixer.hypernet_layers must be 1 or 2, got ", c.hypernet_layers));
      }
      if (c.hypernet_layers == 2 && c.hypernet_embed <= 0) {
        return absl::InvalidArgumentError("mixer.hypernet_embed must be positive");
      }
      if (spec.state_size <= 0) return absl::InvalidArgumentError("QMIX needs a state");
      return absl::OkStatus();
    case MixerKind::kQplex:
      if (c.embed_dim <= 0 || c.qplex_attention_heads <= 0 || c.qplex_attention_embed <= 0 ||
          c.qplex_adv_hypernet_embed <= 0 || c.qplex_num_kernel <= 0) {
        return absl::InvalidArgumentError(
            "mixer: embed_dim, qplex_attention_heads, qplex_attention_embed, "
            "qplex_adv_hypernet_embed and qplex_num_kernel must be positive");
      }
      if (c.qplex_adv_hypernet_layers < 1 || c.qplex_adv_hypernet_layers > 3) {
        return absl::InvalidArgumentError(
            absl::StrCat("mixer.qplex_adv_hypernet_layers must be 1, 2 or 3, got ",
                         c.qplex_adv_hypernet_layers));
      }
      if (spec.state_size <= 0) return absl::InvalidArgumentError("QPLEX needs a state");
      if (c.qplex_weights == QplexWeights::kQatten &&
          (spec.unit_dim <= 0 || spec.unit_dim * spec.n_agents > spec.state_size)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "QPLEX (Qatten weights) needs the environment's unit_dim (got ", spec.unit_dim,
            " with ", spec.n_agents, " agents and state size ", spec.state_size, ")"));
      }
      return absl::OkStatus();
  }
  return absl::InvalidArgumentError("mixer.kind: unknown mixer");
}

template <typename T>
absl::StatusOr<std::unique_ptr<Mixer<T>>> MakeMixer(const MixerConfig& config,
                                                    const EnvironmentSpec& spec, Rng* rng) {
  RETURN_IF_ERROR(ValidateMixerConfig(config, spec));
  switch (config.kind) {
    case MixerKind::kNone:
      return std::unique_ptr<Mixer<T>>();
    case MixerKind::kVdn:
      return std::unique_ptr<Mixer<T>>(new VdnMixer<T>());
    case MixerKind::kQmix:
      return std::unique_ptr<Mixer<T>>(
          new QmixMixer<T>(config, spec.n_agents, spec.state_size, rng));
    case MixerKind::kQplex:
      return std::unique_ptr<Mixer<T>>(new QplexMixer<T>(config, spec, rng));
  }
  return absl::InvalidArgumentError("mixer.kind: unknown mixer");
}

template class Sequential<float>;
template class Sequential<double>;
template absl::StatusOr<std::unique_ptr<Mixer<float>>> MakeMixer(const MixerConfig&,
                                                                 const EnvironmentSpec&, Rng*);
template absl::StatusOr<std::unique_ptr<Mixer<double>>> MakeMixer(const MixerConfig&,
                                                                  const EnvironmentSpec&, Rng*);

}  // namespace cadp
