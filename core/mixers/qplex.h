// QplexMixer: QPLEX's duplex dueling mixer (Wang et al., 2021; cadp-reference section 4.3).
//
//   Q_i' = w_i(s) Q_i + v_i(s),  V_tot = sum_i Q_i',
//   A_tot = sum_i stop_grad(Q_i' - maxQ_i') (lambda_i(s, u) - 1)      (is_minus_one),
//   Q_tot = V_tot + A_tot,
// with maxQ_i' = w_i max_a Q_i + v_i and the DMAQ_SI_Weight attention
//   lambda_i = sum_k (|key_k(s)| + 1e-10) sigmoid(agents_k(s))_i sigmoid(action_k([s; u]))_i.
// Per-agent weights (field `weights`; the fields are registered in qplex.cc):
//   kQatten (the CADP authors' dmaq_qatten): w_i = sum_h softmax_i(sel_h(s) . key_h(u_i) /
//     sqrt(E)) (times |hyper_w_head(s)|_h with weighted_head) + 1e-10, where u_i is agent
//     i's block of unit_dim state entries; v_i = V(s)/N (0 without state_bias). The
//     regularizer attend_reg_coef * sum_h mean(logit_h^2) is returned as the loss term
//     "attend_reg".
//   kGeneral (the QPLEX paper's DMAQer, mixer "dmaq"): w = |hyper_w_final(s)| + 1e-10 and
//     v = V(s) [N] (applied with weighted_head); no regularizer.
// Names follow the PyTorch modules: attention_weight.{key_extractors.h, selector_extractors.h.0,
// selector_extractors.h.2, hyper_w_head.0/.2, V.0/.2}, hyper_w_final.0/.2, V.0/.2,
// si_weight.{key,agents,action}_extractors.k[.0/.2/.4].
#ifndef CADP_CORE_MIXERS_QPLEX_H_
#define CADP_CORE_MIXERS_QPLEX_H_

#include <memory>
#include <vector>

#include "core/mixers/mixer.h"

namespace cadp {

template <typename T>
class QplexMixer : public Mixer<T> {
 public:
  QplexMixer(const MixerParams& params, const EnvironmentSpec& spec, Rng* rng);
  MixerOutput<T> Forward(nn::Tape<T>& tape, const MixerInput<T>& input) override;
  bool needs_actions() const override { return true; }
  void AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) override;

 private:
  // Returns {w [R, N], v [R, N] or [R, 1] (broadcast)}; adds the regularizer to *reg.
  std::pair<nn::Var<T>, nn::Var<T>> Weights(nn::Tape<T>& tape, nn::Var<T> s, nn::Var<T>* reg);
  nn::Var<T> Lambda(nn::Tape<T>& tape, nn::Var<T> s, const nn::Matrix<T>& actions_onehot);

  // The registered fields, read once.
  struct Options {
    bool qatten;  // weights "qatten" (else "general")
    int embed_dim, attention_heads, attention_embed, adv_hypernet_layers, adv_hypernet_embed,
        num_kernel;
    bool weighted_head, state_bias;
    double attend_reg_coef;
  };
  static Options ReadOptions(const MixerParams& params);

  Options opt_;
  int n_agents_, n_actions_, state_size_, unit_dim_;
  // Qatten.
  std::vector<std::unique_ptr<nn::Linear<T>>> key_extractors_;
  std::vector<std::unique_ptr<Sequential<T>>> selector_extractors_;
  std::unique_ptr<Sequential<T>> hyper_w_head_;
  // General.
  std::unique_ptr<Sequential<T>> hyper_w_final_;
  std::unique_ptr<Sequential<T>> v_;  // both
  // DMAQ_SI_Weight.
  std::vector<std::unique_ptr<Sequential<T>>> si_key_, si_agents_, si_action_;
  // Scratch for the forward (constant inputs).
  nn::Matrix<T> unit_t_, state_action_, adv_q_;
};

extern template class QplexMixer<float>;
extern template class QplexMixer<double>;

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_QPLEX_H_
