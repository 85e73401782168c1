// Row-wise ops, over the columns of each row: Softmax, LogSoftmax and LayerNormRows.
#include <vector>

#include "core/nn/ops.h"
#include "core/nn/ops_internal.h"
#include "core/util/logging.h"

namespace cadp::nn {
namespace {

using ops_internal::Mat;
using ops_internal::NodeOf;
using ops_internal::TapeOf;

// ---- Row-wise ----

template <typename T>
void SoftmaxBackward(Tape<T>& tape, Node<T>& n) {
  const auto& y = n.value.array();
  n.aux[0] = (n.grad.array() * y).matrix().rowwise().sum();
  tape.AccumulateGrad(n.in[0], (y * (n.grad.array().colwise() - n.aux[0].col(0).array())).matrix());
}

// aux[0] = softmax.
template <typename T>
void LogSoftmaxBackward(Tape<T>& tape, Node<T>& n) {
  n.aux[1] = n.grad.rowwise().sum();
  tape.AccumulateGrad(
      n.in[0], (n.grad.array() - n.aux[0].array().colwise() * n.aux[1].col(0).array()).matrix());
}

// aux[0] = xhat, aux[1] = 1 / sqrt(var + eps) [R, 1]; in = {x, w?, b?}, i[0] = has w, i[1] = has b.
template <typename T>
void LayerNormBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& xhat = n.aux[0];
  const Index cols = xhat.cols();
  int next = 1;
  Mat<T>& dxhat = n.aux[2];
  if (n.i[0]) {
    const int w_id = n.in[next++];
    const Mat<T>& w = tape.value(w_id);
    dxhat = (n.grad.array().rowwise() * w.row(0).array()).matrix();
    if (tape.requires_grad(w_id)) {
      tape.AccumulateGrad(w_id, (n.grad.array() * xhat.array()).matrix().colwise().sum());
    }
  } else {
    dxhat = n.grad;
  }
  if (n.i[1]) {
    const int b_id = n.in[next++];
    if (tape.requires_grad(b_id)) tape.AccumulateGrad(b_id, n.grad.colwise().sum());
  }
  if (tape.requires_grad(n.in[0])) {
    Mat<T>& stats = n.aux[3];
    stats.resize(xhat.rows(), 2);
    stats.col(0) = dxhat.rowwise().sum() / T(cols);
    stats.col(1) = (dxhat.array() * xhat.array()).matrix().rowwise().sum() / T(cols);
    tape.AccumulateGrad(n.in[0], ((dxhat.array().colwise() - stats.col(0).array() -
                                   xhat.array().colwise() * stats.col(1).array())
                                      .colwise() *
                                  n.aux[1].col(0).array())
                                     .matrix());
  }
}

}  // namespace

template <typename T>
Var<T> Softmax(Var<T> x) {
  Var<T> out = TapeOf(x).NewNode(&SoftmaxBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.aux.resize(1);
  Mat<T>& sums = n.aux[0];
  const Mat<T>& v = x.value();
  sums = v.rowwise().maxCoeff();
  n.value = (v.colwise() - sums.col(0)).array().exp().matrix();
  sums = n.value.rowwise().sum();
  n.value.array().colwise() /= sums.col(0).array();
  return out;
}

template <typename T>
Var<T> LogSoftmax(Var<T> x) {
  Var<T> out = TapeOf(x).NewNode(&LogSoftmaxBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.aux.resize(2);
  Mat<T>& probs = n.aux[0];
  Mat<T>& sums = n.aux[1];
  const Mat<T>& v = x.value();
  sums = v.rowwise().maxCoeff();
  n.value = v.colwise() - sums.col(0);
  sums = n.value.array().exp().matrix().rowwise().sum().array().log().matrix();
  n.value.colwise() -= sums.col(0);
  probs = n.value.array().exp().matrix();
  return out;
}

template <typename T>
Var<T> LayerNormRows(Var<T> x, Var<T> w, Var<T> b, T eps) {
  Tape<T>& tape = TapeOf(x);
  std::vector<Var<T>> inputs = {x};
  if (w.valid()) {
    CADP_CHECK(w.rows() == 1 && w.cols() == x.cols()) << "LayerNorm weight shape";
    inputs.push_back(w);
  }
  if (b.valid()) {
    CADP_CHECK(b.rows() == 1 && b.cols() == x.cols()) << "LayerNorm bias shape";
    inputs.push_back(b);
  }
  Var<T> out = tape.NewNode(&LayerNormBackward<T>, inputs);
  Node<T>& n = NodeOf(out);
  n.i[0] = w.valid();
  n.i[1] = b.valid();
  n.aux.resize(4);
  const Mat<T>& xv = x.value();
  const Index cols = xv.cols();
  Mat<T>& xhat = n.aux[0];
  Mat<T>& rstd = n.aux[1];
  xhat = xv.colwise() - xv.rowwise().mean();
  rstd = ((xhat.array().square().rowwise().sum() / T(cols)) + eps).rsqrt().matrix();
  xhat.array().colwise() *= rstd.col(0).array();
  n.value = xhat;
  if (w.valid()) n.value.array().rowwise() *= w.value().row(0).array();
  if (b.valid()) n.value.rowwise() += b.value().row(0);
  return out;
}

#define CADP_NN_INSTANTIATE_ROWWISE(T) \
  template Var<T> Softmax(Var<T>);     \
  template Var<T> LogSoftmax(Var<T>);  \
  template Var<T> LayerNormRows(Var<T>, Var<T>, Var<T>, T);

CADP_NN_INSTANTIATE_ROWWISE(float)
CADP_NN_INSTANTIATE_ROWWISE(double)

}  // namespace cadp::nn
