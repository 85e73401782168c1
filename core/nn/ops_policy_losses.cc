// The losses of PPO (marlbenchmark/on-policy's r_mappo trainer, ../shared/reference/
// baselines-vd-pg.md 1.7): the clipped surrogate and the clipped Huber value loss, each one node
// with its backward (the min and max pick a branch per row; at a tie both branches have the same
// derivative, so the choice does not matter).
#include <algorithm>
#include <cmath>

#include "core/nn/ops.h"
#include "core/nn/ops_internal.h"
#include "core/util/logging.h"

namespace cadp::nn {
namespace {

using ops_internal::Mat;
using ops_internal::NodeOf;
using ops_internal::TapeOf;

// aux[0]: d loss / d log_prob per row (already scaled by the mask and 1 / sum(mask)).
template <typename T>
void RowGradBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], n.aux[0] * n.grad(0, 0));
}

template <typename T>
T Huber(T e, T delta) {
  const T a = std::abs(e);
  return a <= delta ? e * e / 2 : delta * (a - delta / 2);
}

template <typename T>
T HuberGrad(T e, T delta) {
  return std::abs(e) <= delta ? e : (e > 0 ? delta : -delta);
}

// A per-row loss of x [R, 1] over constants [R, 1] (the mask last): checks the shapes, makes the
// loss node (its aux[0] zeroed for the per-row gradient) and returns 1 / sum(mask) (0 if empty).
template <typename T>
T NewRowLoss(Var<T> x, std::initializer_list<const Matrix<T>*> constants, const char* what,
             Var<T>* out) {
  const Index rows = x.rows();
  CADP_CHECK(x.cols() == 1) << what << ": expected [R, 1] inputs";
  T total = 0;
  for (const Matrix<T>* c : constants) {
    CADP_CHECK(c->rows() == rows && c->cols() == 1) << what << ": expected [" << rows << ", 1]";
    total = c->sum();  // the last one is the mask
  }
  *out = TapeOf(x).NewNode(&RowGradBackward<T>, {x});
  NodeOf(*out).aux.assign(1, Mat<T>::Zero(rows, 1));
  return total != T(0) ? T(1) / total : T(0);
}

}  // namespace

template <typename T>
Var<T> PpoClipLoss(Var<T> log_probs, const Matrix<T>& old_log_probs, const Matrix<T>& advantages,
                   const Matrix<T>& mask, T clip) {
  Var<T> out;
  const T scale =
      NewRowLoss(log_probs, {&old_log_probs, &advantages, &mask}, "PpoClipLoss", &out);
  Node<T>& n = NodeOf(out);
  const Index rows = log_probs.rows();
  T loss = 0;
  for (Index r = 0; r < rows; ++r) {
    const T ratio = std::exp(log_probs.value()(r, 0) - old_log_probs(r, 0));
    const T a = advantages(r, 0);
    const T unclipped = ratio * a;
    const T clipped = std::clamp(ratio, T(1) - clip, T(1) + clip) * a;
    // min(unclipped, clipped): the unclipped branch carries the gradient (ratio * A); the
    // clipped one is constant in log_prob where it binds.
    const bool take_unclipped = unclipped <= clipped;
    loss -= mask(r, 0) * (take_unclipped ? unclipped : clipped);
    n.aux[0](r, 0) = take_unclipped ? -mask(r, 0) * scale * unclipped : T(0);
  }
  n.value.setConstant(1, 1, loss * scale);
  return out;
}

template <typename T>
Var<T> ClippedValueLoss(Var<T> values, const Matrix<T>& old_values, const Matrix<T>& targets,
                        const Matrix<T>& mask, T clip, T huber_delta) {
  Var<T> out;
  const T scale =
      NewRowLoss(values, {&old_values, &targets, &mask}, "ClippedValueLoss", &out);
  Node<T>& n = NodeOf(out);
  const Index rows = values.rows();
  T loss = 0;
  for (Index r = 0; r < rows; ++r) {
    const T v = values.value()(r, 0), v_old = old_values(r, 0);
    const T step = std::clamp(v - v_old, -clip, clip);
    const T e_original = targets(r, 0) - v, e_clipped = targets(r, 0) - (v_old + step);
    const T l_original = Huber(e_original, huber_delta), l_clipped = Huber(e_clipped, huber_delta);
    // max(l_original, l_clipped); the clipped prediction moves with v only inside the clip.
    const bool take_original = l_original >= l_clipped;
    loss += mask(r, 0) * std::max(l_original, l_clipped);
    const T inside = std::abs(v - v_old) < clip ? T(1) : T(0);
    const T d = take_original ? -HuberGrad(e_original, huber_delta)
                              : -HuberGrad(e_clipped, huber_delta) * inside;
    n.aux[0](r, 0) = mask(r, 0) * scale * d;
  }
  n.value.setConstant(1, 1, loss * scale);
  return out;
}

#define CADP_NN_INSTANTIATE_POLICY_LOSSES(T)                                                \
  template Var<T> PpoClipLoss(Var<T>, const Matrix<T>&, const Matrix<T>&, const Matrix<T>&, \
                              T);                                                           \
  template Var<T> ClippedValueLoss(Var<T>, const Matrix<T>&, const Matrix<T>&,              \
                                   const Matrix<T>&, T, T);

CADP_NN_INSTANTIATE_POLICY_LOSSES(float)
CADP_NN_INSTANTIATE_POLICY_LOSSES(double)

}  // namespace cadp::nn
