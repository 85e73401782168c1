#include "core/mixers/qtran.h"

#include "core/mixers/registry.h"
#include "core/nn/ops.h"

namespace cadp {

namespace {

struct QtranSizes {
  std::vector<nn::Index> q, v, action_encoding;
};

QtranSizes Sizes(int embed_dim, bool big, int hidden_dim, const EnvironmentSpec& spec) {
  const nn::Index E = embed_dim, S = spec.state_size, D = hidden_dim + spec.n_actions;
  QtranSizes s{{S + D, E, E}, {S, E, E}, {D, D, D}};
  if (big) {
    s.q.push_back(E);
    s.v.push_back(E);
  }
  s.q.push_back(1);
  s.v.push_back(1);
  return s;
}

double Count(const std::vector<nn::Index>& sizes) {
  return SequentialParameterCount(std::vector<double>(sizes.begin(), sizes.end()));
}

}  // namespace

template <typename T>
QtranJointNetwork<T>::QtranJointNetwork(int embed_dim, bool big, int hidden_dim,
                                        const EnvironmentSpec& spec, Rng* rng)
    : n_agents_(spec.n_agents) {
  const QtranSizes s = Sizes(embed_dim, big, hidden_dim, spec);
  // PyMARL's construction order: Q, V, action_encoding.
  q_ = std::make_unique<Sequential<T>>(s.q, true, rng);
  v_ = std::make_unique<Sequential<T>>(s.v, true, rng);
  action_encoding_ = std::make_unique<Sequential<T>>(s.action_encoding, true, rng);
}

template <typename T>
nn::Var<T> QtranJointNetwork<T>::JointQ(nn::Tape<T>& tape, nn::Var<T> states, nn::Var<T> hidden,
                                        const nn::Matrix<T>* actions_onehot) {
  const nn::Index R = states.rows(), N = n_agents_;
  nn::Var<T> e =
      action_encoding_->Forward(tape, nn::ConcatCols<T>({hidden, tape.InputRef(actions_onehot)}));
  // Sum over each transition's N agent rows: [R*N, D] viewed as [R, N*D], its N column blocks.
  const nn::Index D = e.cols();
  nn::Var<T> blocks = nn::Reshape(e, R, N * D);
  nn::Var<T> sum = nn::SliceCols(blocks, 0, D);
  for (nn::Index i = 1; i < N; ++i) sum = nn::Add(sum, nn::SliceCols(blocks, i * D, D));
  return q_->Forward(tape, nn::ConcatCols<T>({states, sum}));
}

template <typename T>
nn::Var<T> QtranJointNetwork<T>::V(nn::Tape<T>& tape, nn::Var<T> states) {
  return v_->Forward(tape, states);
}

template <typename T>
void QtranJointNetwork<T>::AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) {
  q_->AppendParameters(nn::JoinName(prefix, "Q"), out);
  v_->AppendParameters(nn::JoinName(prefix, "V"), out);
  action_encoding_->AppendParameters(nn::JoinName(prefix, "action_encoding"), out);
}

template <typename T>
double QtranJointNetwork<T>::ParameterCount(int embed_dim, bool big, int hidden_dim,
                                            const EnvironmentSpec& spec) {
  const QtranSizes s = Sizes(embed_dim, big, hidden_dim, spec);
  return Count(s.q) + Count(s.v) + Count(s.action_encoding);
}

template class QtranJointNetwork<float>;
template class QtranJointNetwork<double>;

}  // namespace cadp
