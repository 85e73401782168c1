// Differentiable ops on the tape (core/nn/tape.h). Each returns a new Var on the inputs' tape and
// records its backward. Shapes follow core/nn/tensor.h: [rows, cols] with rows = batch entries.
// Shape errors are programming errors and abort with a message (CADP_CHECK).
//
// Broadcasting (Add, Sub, Mul, Div, MulConst, MaskedSum, MaskedMean): the second operand is
// either the first's shape, a [1, C] row (applied to every row), an [R, 1] column (applied to
// every column) or [1, 1].
//
// Example:
//   auto q = MatMulNT(x, tape.Param(&w));           // x w^T, PyTorch's Linear without bias
//   auto y = Relu(Add(q, tape.Param(&b)));           // bias [1, out] broadcast over rows
//   auto z = LinearOp(x, tape.Param(&w), tape.Param(&b), Activation::kRelu);  // the same, fused
//   auto taken = GatherCols(y, actions);             // [R, 1], the chosen action's value
//   auto loss = MaskedMean(Square(Sub(taken, target)), mask);
//
// The definitions, by topic (each instantiated for float and double): ops_products.cc,
// ops_elementwise.cc (elementwise and unary), ops_rowwise.cc, ops_shape.cc (shape and indexing),
// ops_reductions.cc (reductions and losses), ops_policy_losses.cc (PPO), and the fused kernels in ops_gru.cc and
// ops_attention.cc.
#ifndef CADP_CORE_NN_OPS_H_
#define CADP_CORE_NN_OPS_H_

#include <vector>

#include "core/nn/tape.h"

namespace cadp::nn {

// ---- Products ----
// a [m, k] x b [k, n].
template <typename T>
Var<T> MatMul(Var<T> a, Var<T> b);
// a [m, k] x b^T with b [n, k] (a weight stored [out, in], as PyTorch does).
template <typename T>
Var<T> MatMulNT(Var<T> a, Var<T> b);
// An activation fused into LinearOp: applied to each block of rows while it is in cache, and its
// backward folded into the bias-gradient pass.
enum class Activation { kNone, kRelu };
// PyTorch's Linear, fused: act(x [R, in] w^T (w [out, in]) + bias ([1, out]; pass an invalid
// Var() for none)).
template <typename T>
Var<T> LinearOp(Var<T> x, Var<T> w, Var<T> bias, Activation act = Activation::kNone);
// Block-diagonal batch of small products: a [G*m, k], b [G*k, n] -> [G*m, n], block g of the
// result = a's rows [g*m, (g+1)*m) times b's rows [g*k, (g+1)*k). (QMIX's per-row hypernetwork
// weights: q [B*T, N] as G = B*T blocks of [1, N] times W1 [B*T*N, E].)
template <typename T>
Var<T> BatchMatMul(Var<T> a, Var<T> b, Index groups);

// ---- Elementwise, with broadcasting of b ----
template <typename T>
Var<T> Add(Var<T> a, Var<T> b);
template <typename T>
Var<T> Sub(Var<T> a, Var<T> b);
template <typename T>
Var<T> Mul(Var<T> a, Var<T> b);
template <typename T>
Var<T> Div(Var<T> a, Var<T> b);
// x * s + c for scalars s and c.
template <typename T>
Var<T> Affine(Var<T> x, T scale, T shift);
template <typename T>
Var<T> Scale(Var<T> x, T scale) {
  return Affine(x, scale, T(0));
}
template <typename T>
Var<T> AddScalar(Var<T> x, T shift) {
  return Affine(x, T(1), shift);
}
// x * mask for a constant mask (same broadcasting as Mul); no gradient to the mask.
template <typename T>
Var<T> MulConst(Var<T> x, const Matrix<T>& mask);

// ---- Unary ----
template <typename T>
Var<T> Relu(Var<T> x);
// ELU with alpha = 1 (PyTorch's default).
template <typename T>
Var<T> Elu(Var<T> x);
template <typename T>
Var<T> Tanh(Var<T> x);
template <typename T>
Var<T> Sigmoid(Var<T> x);
template <typename T>
Var<T> Abs(Var<T> x);  // gradient sign(x), 0 at 0 (as PyTorch)
template <typename T>
Var<T> Exp(Var<T> x);
template <typename T>
Var<T> Log(Var<T> x);
template <typename T>
Var<T> Square(Var<T> x);
// The same value with no gradient flowing back (PyTorch's detach); no copy.
template <typename T>
Var<T> StopGradient(Var<T> x);

// ---- Row-wise ----
// Softmax / log-softmax over the columns of each row.
template <typename T>
Var<T> Softmax(Var<T> x);
template <typename T>
Var<T> LogSoftmax(Var<T> x);
// Per-row LayerNorm over the columns: (x - mean) / sqrt(var + eps) * w + b, biased variance as
// PyTorch; w and b are [1, C] (either may be an invalid Var() for none).
template <typename T>
Var<T> LayerNormRows(Var<T> x, Var<T> w, Var<T> b, T eps);

// ---- Shape ----
template <typename T>
Var<T> ConcatCols(const std::vector<Var<T>>& parts);
template <typename T>
Var<T> SliceCols(Var<T> x, Index start, Index count);
template <typename T>
Var<T> ConcatRows(const std::vector<Var<T>>& parts);
template <typename T>
Var<T> SliceRows(Var<T> x, Index start, Index count);
// Same row-major elements, new shape (rows * cols must match).
template <typename T>
Var<T> Reshape(Var<T> x, Index rows, Index cols);

// ---- Indexing and reductions ----
// [index.size(), C]: row k = x's row index[k] (any order, repeats allowed; the gradient
// scatter-adds back). Reorders batch-major rows (b, t, i) into time-major (t, b, i) and back.
template <typename T>
Var<T> GatherRows(Var<T> x, const std::vector<int>& index);
// [R, 1]: x(r, index[r]) (the chosen action's Q). index.size() == R, each in [0, C).
template <typename T>
Var<T> GatherCols(Var<T> x, const std::vector<int>& index);
// [R, 1]: the row maximum over columns with avail(r, c) != 0 (avail [R, C], at least one per
// row); the gradient goes to the first maximal available column.
template <typename T>
Var<T> MaskedMaxCols(Var<T> x, const Matrix<T>& avail);
// The index of the first maximal available column per row (double Q's argmax); no tape.
template <typename T>
std::vector<int> MaskedArgmaxCols(const Matrix<T>& x, const Matrix<T>& avail);
// [1, 1] sum / mean of all elements.
template <typename T>
Var<T> Sum(Var<T> x);
template <typename T>
Var<T> Mean(Var<T> x);
// [R, 1] sums over the columns of each row; [1, C] sums over the rows of each column.
template <typename T>
Var<T> SumCols(Var<T> x);
template <typename T>
Var<T> SumRows(Var<T> x);
// [1, 1]: sum(x * mask) and sum(x * mask) / sum(mask) (mask broadcast as in Mul, constant;
// MaskedMean of an all-zero mask is 0).
template <typename T>
Var<T> MaskedSum(Var<T> x, const Matrix<T>& mask);
template <typename T>
Var<T> MaskedMean(Var<T> x, const Matrix<T>& mask);

// ---- Losses ----
// [1, 1] mean over all elements of (a - b)^2.
template <typename T>
Var<T> MseLoss(Var<T> a, Var<T> b);
// [1, 1] mean over rows of -log_softmax(logits)(r, target[r]); this is also KL(onehot || p),
// since a one-hot target has zero entropy.
template <typename T>
Var<T> CrossEntropyOneHot(Var<T> logits, const std::vector<int>& target);
// PPO's clipped surrogate (ops_policy_losses.cc), [1, 1]: with ratio = exp(log_probs - old),
//   -sum_r mask_r min(ratio_r A_r, clip(ratio_r, 1 - clip, 1 + clip) A_r) / sum_r mask_r.
// log_probs [R, 1] (the new policy's log pi(a_r)); the other three are constants [R, 1].
template <typename T>
Var<T> PpoClipLoss(Var<T> log_probs, const Matrix<T>& old_log_probs, const Matrix<T>& advantages,
                   const Matrix<T>& mask, T clip);
// PPO's clipped value loss with a Huber error (on-policy's use_clipped_value_loss and
// use_huber_loss), [1, 1]: with v_clip = v_old + clip(v - v_old, -clip, clip),
//   sum_r mask_r max(huber(target - v), huber(target - v_clip)) / sum_r mask_r.
// values [R, 1]; old_values, targets and mask constants [R, 1] (an all-ones mask: a plain mean).
template <typename T>
Var<T> ClippedValueLoss(Var<T> values, const Matrix<T>& old_values, const Matrix<T>& targets,
                        const Matrix<T>& mask, T clip, T huber_delta);

// ---- Fused kernels (hand-written backward) ----
// GRU recurrence (PyTorch GRUCell, gates r, z, n) unrolled over `steps` time blocks of R rows:
//   gi [steps*R, 3H] = x W_ih^T + b_ih for all steps (one large GEMM outside),
//   w_hh [3H, H], b_hh [1, 3H], h0 [R, H]  ->  [steps*R, H], the hidden state after each step.
// r = s(gi_r + gh_r), z = s(gi_z + gh_z), n = tanh(gi_n + r * gh_n), h' = (1 - z) n + z h with
// gh = h W_hh^T + b_hh. Backward is backpropagation through time with one GEMM per step for dh;
// the weight gradient is one large GEMM over all steps.
template <typename T>
Var<T> GruRecurrence(Var<T> gi, Var<T> w_hh, Var<T> b_hh, Var<T> h0, Index steps);
// Multi-head attention weights over groups of `group` consecutive rows (one environment, one
// time step). q, k: [G*group, heads*E], head h in columns [h*E, (h+1)*E). Returns the confidence
// [G*heads*group, group]: row (g*heads + h)*group + i holds softmax_j(q_i . k_j * scale) of head
// h (the authors' (B*K, n, n) order). key_mask, if not null, is [G*group, 1]: key j with 0 is
// left out of every row except its own (a row never becomes empty).
template <typename T>
Var<T> AttentionWeights(Var<T> q, Var<T> k, Index group, Index heads, T scale,
                        const Matrix<T>* key_mask = nullptr);
// z [G*group, heads*E]: z_i (head h) = sum_j c(g,h,i,j) v_j (head h), for c from
// AttentionWeights and v [G*group, heads*E].
template <typename T>
Var<T> AttentionApply(Var<T> c, Var<T> v, Index group, Index heads);

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_OPS_H_
