// QtranJointNetwork: QTRAN-base's joint action-value network and state value (Son et al., 2019)
// as PyMARL builds it (mixer qtran_base, qtran_arch qtran_paper), on the tape:
//   e_i = action_encoding([h_i; onehot(u_i)]),  action_encoding = Linear(H+A, H+A)-ReLU-
//         Linear(H+A, H+A), over each agent's GRU state h_i and its action u_i;
//   Q_jt(s, h, u) = Q([s; sum_i e_i]),  Q = Linear(S+H+A, E)-ReLU-Linear(E, E)-ReLU-Linear(E, 1);
//   V_jt(s) = V(s),  V = Linear(S, E)-ReLU-Linear(E, E)-ReLU-Linear(E, 1);
// with E = mixing_embed_dim (64). network_size "big" adds one Linear(E, E)-ReLU to Q and to V.
// The encodings are summed over agents (permutation-invariant); V reads the state, not the
// agents' features (PyMARL; the paper builds it from the hidden features).
//
// It is not in the mixer registry: it reads the agents' hidden states and the joint action and
// returns two values, so it is no Mixer; the qtran_learner (core/learners/qtran_learner.h) builds
// it from learner.qtran.*. Parameter names are PyMARL's QTranBase state_dict names (Q.0.weight,
// ..., V.4.bias, action_encoding.0.weight, action_encoding.2.bias).
//
// Not thread-safe: a learner owns it.
//
// Example:
//   QtranJointNetwork<double> joint(/*embed_dim=*/64, /*big=*/false, /*hidden_dim=*/64, spec,
//                                   &rng);
//   nn::Var<double> q_jt = joint.JointQ(tape, states, hidden, onehot);  // [R, 1]
//   nn::Var<double> v = joint.V(tape, states);                          // [R, 1]
#ifndef CADP_CORE_MIXERS_QTRAN_H_
#define CADP_CORE_MIXERS_QTRAN_H_

#include <memory>

#include "core/mixers/mixer.h"

namespace cadp {

template <typename T>
class QtranJointNetwork : public nn::Module<T> {
 public:
  QtranJointNetwork(int embed_dim, bool big, int hidden_dim, const EnvironmentSpec& spec, Rng* rng);
  // states [R, S], hidden [R*N, H] (agent rows r*N + i), actions_onehot [R*N, A] -> [R, 1].
  nn::Var<T> JointQ(nn::Tape<T>& tape, nn::Var<T> states, nn::Var<T> hidden,
                    const nn::Matrix<T>* actions_onehot);
  // states [R, S] -> [R, 1].
  nn::Var<T> V(nn::Tape<T>& tape, nn::Var<T> states);
  // Q, V, action_encoding (PyMARL's order).
  void AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) override;

  // For memory estimates, without building it.
  static double ParameterCount(int embed_dim, bool big, int hidden_dim,
                               const EnvironmentSpec& spec);

 private:
  int n_agents_;
  std::unique_ptr<Sequential<T>> q_, v_, action_encoding_;
};

extern template class QtranJointNetwork<float>;
extern template class QtranJointNetwork<double>;

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_QTRAN_H_
