#include "core/mixers/feedforward.h"

#include "core/mixers/registry.h"
#include "core/nn/ops.h"

namespace cadp {

namespace {

std::vector<nn::Index> NetSizes(int embed_dim, const EnvironmentSpec& spec) {
  const nn::Index E = embed_dim;
  return {spec.state_size + spec.n_agents, E, E, E, 1};
}

}  // namespace

template <typename T>
FeedForwardMixer<T>::FeedForwardMixer(int embed_dim, const EnvironmentSpec& spec, Rng* rng)
    : net_(std::make_unique<Sequential<T>>(NetSizes(embed_dim, spec), true, rng)),
      v_(std::make_unique<Sequential<T>>(std::vector<nn::Index>{spec.state_size, embed_dim, 1},
                                         true, rng)) {}

template <typename T>
MixerOutput<T> FeedForwardMixer<T>::Forward(nn::Tape<T>& tape, const MixerInput<T>& in) {
  nn::Var<T> x = nn::ConcatCols<T>({in.states, in.agent_qs});
  return {nn::Add(net_->Forward(tape, x), v_->Forward(tape, in.states)), {}};
}

template <typename T>
void FeedForwardMixer<T>::AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) {
  net_->AppendParameters(nn::JoinName(prefix, "net"), out);
  v_->AppendParameters(nn::JoinName(prefix, "V"), out);
}

template <typename T>
double FeedForwardMixer<T>::ParameterCount(int embed_dim, const EnvironmentSpec& spec) {
  std::vector<double> net;
  for (nn::Index s : NetSizes(embed_dim, spec)) net.push_back(static_cast<double>(s));
  return SequentialParameterCount(net) +
         SequentialParameterCount(
             {static_cast<double>(spec.state_size), static_cast<double>(embed_dim), 1.0});
}

template class FeedForwardMixer<float>;
template class FeedForwardMixer<double>;

}  // namespace cadp
