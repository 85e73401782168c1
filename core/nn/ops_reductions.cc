// Reductions (Sum, Mean, SumCols, SumRows, MaskedSum, MaskedMean) and the losses (MseLoss,
// CrossEntropyOneHot).
#include <cmath>
#include <vector>

#include "core/nn/ops.h"
#include "core/nn/ops_internal.h"
#include "core/util/logging.h"

namespace cadp::nn {
namespace {

using ops_internal::Broadcast;
using ops_internal::BroadcastKind;
using ops_internal::Expand;
using ops_internal::Mat;
using ops_internal::NodeOf;
using ops_internal::TapeOf;

// ---- Reductions ----

template <typename T>
void SumBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& x = tape.value(n.in[0]);
  tape.AccumulateGrad(n.in[0], Mat<T>::Constant(x.rows(), x.cols(), n.grad(0, 0) * n.s[0]));
}

template <typename T>
void SumColsBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& x = tape.value(n.in[0]);
  tape.AccumulateGrad(n.in[0], n.grad.col(0).replicate(1, x.cols()));
}

template <typename T>
void SumRowsBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& x = tape.value(n.in[0]);
  tape.AccumulateGrad(n.in[0], n.grad.row(0).replicate(x.rows(), 1));
}

// aux[0] = mask expanded; s[0] = 1 or 1 / sum(mask).
template <typename T>
void MaskedSumBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], n.aux[0] * (n.grad(0, 0) * n.s[0]));
}

// ---- Losses ----

// aux[0] = a - b.
template <typename T>
void MseBackward(Tape<T>& tape, Node<T>& n) {
  const T scale = T(2) * n.grad(0, 0) / T(n.aux[0].size());
  if (tape.requires_grad(n.in[0])) tape.AccumulateGrad(n.in[0], n.aux[0] * scale);
  if (tape.requires_grad(n.in[1])) tape.AccumulateGrad(n.in[1], n.aux[0] * (-scale));
}

// aux[0] = softmax(logits).
template <typename T>
void CrossEntropyBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& p = n.aux[0];
  Mat<T>& d = n.aux[1];
  d = p;
  for (Index r = 0; r < d.rows(); ++r) d(r, n.idx[r]) -= T(1);
  tape.AccumulateGrad(n.in[0], d * (n.grad(0, 0) / T(d.rows())));
}

}  // namespace

template <typename T>
Var<T> Sum(Var<T> x) {
  Var<T> out = TapeOf(x).NewNode(&SumBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.value.setConstant(1, 1, x.value().sum());
  n.s[0] = T(1);
  return out;
}

template <typename T>
Var<T> Mean(Var<T> x) {
  Var<T> out = TapeOf(x).NewNode(&SumBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.s[0] = T(1) / T(x.value().size());
  n.value.setConstant(1, 1, x.value().sum() * n.s[0]);
  return out;
}

template <typename T>
Var<T> SumCols(Var<T> x) {
  Var<T> out = TapeOf(x).NewNode(&SumColsBackward<T>, {x});
  NodeOf(out).value = x.value().rowwise().sum();
  return out;
}

template <typename T>
Var<T> SumRows(Var<T> x) {
  Var<T> out = TapeOf(x).NewNode(&SumRowsBackward<T>, {x});
  NodeOf(out).value = x.value().colwise().sum();
  return out;
}

template <typename T>
Var<T> MaskedSum(Var<T> x, const Matrix<T>& mask) {
  const Broadcast kind = BroadcastKind(x.rows(), x.cols(), mask.rows(), mask.cols());
  Var<T> out = TapeOf(x).NewNode(&MaskedSumBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.aux.resize(1);
  Expand(mask, kind, x.rows(), x.cols(), &n.aux[0]);
  n.s[0] = T(1);
  n.value.setConstant(1, 1, (x.value().array() * n.aux[0].array()).sum());
  return out;
}

template <typename T>
Var<T> MaskedMean(Var<T> x, const Matrix<T>& mask) {
  Var<T> out = MaskedSum(x, mask);
  Node<T>& n = NodeOf(out);
  const T total = n.aux[0].sum();
  n.s[0] = total != T(0) ? T(1) / total : T(0);
  n.value(0, 0) *= n.s[0];
  return out;
}

template <typename T>
Var<T> MseLoss(Var<T> a, Var<T> b) {
  CADP_CHECK(a.rows() == b.rows() && a.cols() == b.cols()) << "MseLoss: shapes differ";
  Var<T> out = TapeOf(a).NewNode(&MseBackward<T>, {a, b});
  Node<T>& n = NodeOf(out);
  n.aux.resize(1);
  n.aux[0] = a.value() - b.value();
  n.value.setConstant(1, 1, n.aux[0].squaredNorm() / T(n.aux[0].size()));
  return out;
}

template <typename T>
Var<T> CrossEntropyOneHot(Var<T> logits, const std::vector<int>& target) {
  CADP_CHECK(static_cast<Index>(target.size()) == logits.rows()) << "one target per row";
  Var<T> out = TapeOf(logits).NewNode(&CrossEntropyBackward<T>, {logits});
  Node<T>& n = NodeOf(out);
  const Mat<T>& x = logits.value();
  n.aux.resize(2);
  Mat<T>& p = n.aux[0];
  Mat<T>& sums = n.aux[1];
  sums = x.rowwise().maxCoeff();
  p = (x.colwise() - sums.col(0)).array().exp().matrix();
  sums = p.rowwise().sum();
  p.array().colwise() /= sums.col(0).array();
  n.idx.assign(target.begin(), target.end());
  T total = 0;
  for (Index r = 0; r < x.rows(); ++r) {
    CADP_CHECK(target[r] >= 0 && target[r] < x.cols()) << "target out of range";
    total -= std::log(p(r, target[r]));
  }
  n.value.setConstant(1, 1, total / T(x.rows()));
  return out;
}

#define CADP_NN_INSTANTIATE_REDUCTIONS(T)               \
  template Var<T> Sum(Var<T>);                          \
  template Var<T> Mean(Var<T>);                         \
  template Var<T> SumCols(Var<T>);                      \
  template Var<T> SumRows(Var<T>);                      \
  template Var<T> MaskedSum(Var<T>, const Matrix<T>&);  \
  template Var<T> MaskedMean(Var<T>, const Matrix<T>&); \
  template Var<T> MseLoss(Var<T>, Var<T>);              \
  template Var<T> CrossEntropyOneHot(Var<T>, const std::vector<int>&);

CADP_NN_INSTANTIATE_REDUCTIONS(float)
CADP_NN_INSTANTIATE_REDUCTIONS(double)

}  // namespace cadp::nn
