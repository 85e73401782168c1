// Layers with PyTorch semantics and PyTorch state_dict names: Linear, GRUCell,
// MultiHeadSelfAttention (the CADP agent's advice block), LayerNorm; and the initializers
// (PyTorch's defaults, uniform, orthogonal with gain).
//
// Each layer owns its Parameters and is a Module; Forward records onto a Tape and returns Vars.
// Initialization draws from a caller's cadp::Rng, so a seed fixes every weight. Not thread-safe.
//
// Example (one CADP agent step for B environments of N agents, x [B*N, d_in]):
//   cadp::Rng rng(1);
//   cadp::nn::Linear<float> fc1(d_in, 64, /*bias=*/true, &rng);
//   cadp::nn::GRUCell<float> rnn(64, 64, &rng);
//   cadp::nn::MultiHeadSelfAttention<float> att(d_in, /*heads=*/4, /*head_dim=*/32, &rng);
//   auto e = Relu(fc1.Forward(tape, x));
//   auto h_next = rnn.Forward(tape, e, h);
//   auto advice = att.Forward(tape, x, /*group=*/N);  // advice.z [B*N, 128], advice.confidence
#ifndef CADP_CORE_NN_LAYERS_H_
#define CADP_CORE_NN_LAYERS_H_

#include "core/nn/ops.h"
#include "core/nn/parameter.h"
#include "core/nn/tape.h"
#include "core/util/rng.h"

namespace cadp::nn {

// Fills p->value with U(-bound, bound).
template <typename T>
void InitUniform(Parameter<T>* p, double bound, Rng* rng);
// Fills p->value ([rows, cols], as PyTorch flattens trailing dimensions) with a (semi-)orthogonal
// matrix times `gain`: QR of a standard normal matrix with the signs of R's diagonal folded into
// Q, as torch.nn.init.orthogonal_ does (same distribution, not the same numbers).
template <typename T>
void InitOrthogonal(Parameter<T>* p, double gain, Rng* rng);
template <typename T>
void InitConstant(Parameter<T>* p, T value);

// Linear: y = x W^T + b; weight [out, in], bias [out]. PyTorch's default init:
// W, b ~ U(-1/sqrt(in), 1/sqrt(in)).
template <typename T>
class Linear : public Module<T> {
 public:
  Linear(Index in_features, Index out_features, bool bias, Rng* rng);

  // x [R, in] -> act([R, out]); Activation::kRelu fuses the ReLU that follows most layers.
  Var<T> Forward(Tape<T>& tape, Var<T> x, Activation act = Activation::kNone);

  Index in_features() const { return weight_.value.cols(); }
  Index out_features() const { return weight_.value.rows(); }
  bool has_bias() const { return has_bias_; }
  Parameter<T>& weight() { return weight_; }
  Parameter<T>& bias() { return bias_; }
  // "weight", then "bias" (when present).
  void AppendParameters(absl::string_view prefix, ParameterList<T>* out) override;

 private:
  bool has_bias_;
  Parameter<T> weight_;
  Parameter<T> bias_;
};

// GRUCell with PyTorch semantics (gates r, z, n in that order in the stacked weights):
//   r = s(W_ir x + b_ir + W_hr h + b_hr), z = s(W_iz x + b_iz + W_hz h + b_hz),
//   n = tanh(W_in x + b_in + r * (W_hn h + b_hn)), h' = (1 - z) * n + z * h.
// Parameters weight_ih [3H, in], weight_hh [3H, H], bias_ih [3H], bias_hh [3H], all
// U(-1/sqrt(H), 1/sqrt(H)) initially. Both entry points run the fused recurrence kernel.
template <typename T>
class GRUCell : public Module<T> {
 public:
  GRUCell(Index input_size, Index hidden_size, Rng* rng);

  // One step: x [R, in], h [R, H] -> h' [R, H].
  Var<T> Forward(Tape<T>& tape, Var<T> x, Var<T> h);
  // `steps` steps over time-major rows: x [steps*R, in] (rows of step t at [t*R, (t+1)*R)),
  // h0 [R, H] -> [steps*R, H], the hidden state after each step. The input projection is one
  // GEMM over all steps; only h W_hh^T runs step by step.
  Var<T> Unroll(Tape<T>& tape, Var<T> x, Var<T> h0, Index steps);

  Index input_size() const { return weight_ih_.value.cols(); }
  Index hidden_size() const { return weight_hh_.value.cols(); }
  Parameter<T>& weight_ih() { return weight_ih_; }
  Parameter<T>& weight_hh() { return weight_hh_; }
  Parameter<T>& bias_ih() { return bias_ih_; }
  Parameter<T>& bias_hh() { return bias_hh_; }
  // "weight_ih", "weight_hh", "bias_ih", "bias_hh".
  void AppendParameters(absl::string_view prefix, ParameterList<T>* out) override;

 private:
  Parameter<T> weight_ih_;
  Parameter<T> weight_hh_;
  Parameter<T> bias_ih_;
  Parameter<T> bias_hh_;
};

// MultiHeadSelfAttention as in the CADP agent (cadp-reference.md section 1.3): q, k and v are
// bias-free projections of the agent input (toqueries, tokeys, tovalues, each [heads*E, in],
// PyTorch Linear init), head h uses columns [h*E, (h+1)*E); the confidence of head h is
// c_ij = softmax_j(q_i . k_j / sqrt(E)) over all agents of the same group (one environment at
// one time step) including i itself; z_i = sum_j c_ij v_j, heads concatenated head-major. There is
// no output projection (the agent's fc2 plays that role).
template <typename T>
class MultiHeadSelfAttention : public Module<T> {
 public:
  struct Output {
    Var<T> z;           // [G*N, heads*E], the advice messages
    Var<T> confidence;  // [G*heads*N, N], row (g*heads + h)*N + i = c^h_i of group g
    Var<T> values;      // [G*N, heads*E], each agent's own v (the decentralized z = v_i)
  };

  MultiHeadSelfAttention(Index input_size, Index heads, Index head_dim, Rng* rng);

  // x [G*N, in] with the N agents of each group in consecutive rows. agent_mask, if not null, is
  // [G*N, 1] with 0 for agents whose keys are left out of the other agents' softmax (dead
  // agents); every agent still attends to itself.
  Output Forward(Tape<T>& tape, Var<T> x, Index group, const Matrix<T>* agent_mask = nullptr);

  Index heads() const { return heads_; }
  Index head_dim() const { return head_dim_; }
  Linear<T>& toqueries() { return toqueries_; }
  Linear<T>& tokeys() { return tokeys_; }
  Linear<T>& tovalues() { return tovalues_; }
  // "toqueries.weight", "tokeys.weight", "tovalues.weight".
  void AppendParameters(absl::string_view prefix, ParameterList<T>* out) override;

 private:
  Index heads_;
  Index head_dim_;
  Linear<T> toqueries_;
  Linear<T> tokeys_;
  Linear<T> tovalues_;
};

// LayerNorm over the last dimension with elementwise affine (weight 1, bias 0 initially).
template <typename T>
class LayerNorm : public Module<T> {
 public:
  explicit LayerNorm(Index features, T eps = T(1e-5));

  Var<T> Forward(Tape<T>& tape, Var<T> x);

  Parameter<T>& weight() { return weight_; }
  Parameter<T>& bias() { return bias_; }
  // "weight", "bias".
  void AppendParameters(absl::string_view prefix, ParameterList<T>* out) override;

 private:
  T eps_;
  Parameter<T> weight_;
  Parameter<T> bias_;
};

extern template class Linear<float>;
extern template class Linear<double>;
extern template class GRUCell<float>;
extern template class GRUCell<double>;
extern template class MultiHeadSelfAttention<float>;
extern template class MultiHeadSelfAttention<double>;
extern template class LayerNorm<float>;
extern template class LayerNorm<double>;

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_LAYERS_H_
