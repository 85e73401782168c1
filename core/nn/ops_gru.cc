// The fused GRU recurrence (GruRecurrence): the forward unrolled over the steps, one GEMM per
// step, and its hand-written backpropagation through time.
#include "core/nn/ops.h"
#include "core/nn/ops_internal.h"
#include "core/util/logging.h"

namespace cadp::nn {
namespace {

using ops_internal::Mat;
using ops_internal::NodeOf;
using ops_internal::Op;
using ops_internal::Product;
using ops_internal::TapeOf;

// in = {gi, w_hh, b_hh, h0}; i[0] = steps; aux[0] = gh (with b_hh), aux[1] = activated r, z, n;
// backward scratch aux[2] = dh carry, aux[3] = dgh.

template <typename T>
void GruBackward(Tape<T>& tape, Node<T>& n) {
  const Index steps = n.i[0];
  const Mat<T>& gi = tape.value(n.in[0]);
  const Mat<T>& w = tape.value(n.in[1]);
  const Mat<T>& h0 = tape.value(n.in[3]);
  const Index rows = h0.rows(), hidden = h0.cols();
  const Mat<T>& gh = n.aux[0];
  const Mat<T>& act = n.aux[1];
  const Mat<T>& hs = n.value;
  Mat<T>& carry = n.aux[2];
  Mat<T>& dgh = n.aux[3];
  dgh.resize(gi.rows(), gi.cols());
  carry.setZero(rows, hidden);
  const bool need_gi = tape.requires_grad(n.in[0]);
  bool gi_overwrite = false;
  Mat<T>* dgi = need_gi ? &tape.GradFor(n.in[0], &gi_overwrite) : nullptr;
  const bool need_h0 = tape.requires_grad(n.in[3]);
  for (Index t = steps - 1; t >= 0; --t) {
    const auto hprev = t == 0 ? h0.middleRows(0, rows) : hs.middleRows((t - 1) * rows, rows);
    const auto a = act.middleRows(t * rows, rows);
    const auto r = a.leftCols(hidden).array();
    const auto z = a.middleCols(hidden, hidden).array();
    const auto nn = a.rightCols(hidden).array();
    auto d = dgh.middleRows(t * rows, rows);
    // carry += dHs_t: the total gradient of h_t.
    carry += n.grad.middleRows(t * rows, rows);
    const auto dh = carry.array();
    // dn_pre -> third block of dgi; dgh_n = dn_pre * r.
    d.rightCols(hidden).array() = dh * (T(1) - z) * (T(1) - nn.square());
    d.middleCols(hidden, hidden).array() = dh * (hprev.array() - nn) * z * (T(1) - z);
    d.leftCols(hidden).array() = d.rightCols(hidden).array() *
                                 gh.middleRows(t * rows, rows).rightCols(hidden).array() * r *
                                 (T(1) - r);
    if (need_gi) {
      auto g = dgi->middleRows(t * rows, rows);
      if (gi_overwrite) {
        g.leftCols(2 * hidden) = d.leftCols(2 * hidden);
        g.rightCols(hidden) = d.rightCols(hidden);
      } else {
        g.leftCols(2 * hidden) += d.leftCols(2 * hidden);
        g.rightCols(hidden) += d.rightCols(hidden);
      }
    }
    d.rightCols(hidden).array() *= r;
    if (t > 0 || need_h0) {
      carry.array() *= z;
      Product(carry, false, Op(d), false, Op(w), false);
      tape.AddGemmFlops(rows, hidden, 3 * hidden);
    }
  }
  if (need_h0) tape.AccumulateGrad(n.in[3], carry);
  if (tape.requires_grad(n.in[1])) {
    Mat<T>& gw = tape.ZeroedGrad(n.in[1]);
    Product(gw, true, Op(dgh.middleRows(0, rows)), false, Op(h0), false);
    if (steps > 1) {
      Product(gw, true, Op(dgh.middleRows(rows, (steps - 1) * rows)), false,
              Op(hs.middleRows(0, (steps - 1) * rows)), false);
    }
    tape.AddGemmFlops(3 * hidden, hidden, steps * rows);
  }
  if (tape.requires_grad(n.in[2])) tape.AccumulateGrad(n.in[2], dgh.colwise().sum());
}

}  // namespace

template <typename T>
Var<T> GruRecurrence(Var<T> gi, Var<T> w_hh, Var<T> b_hh, Var<T> h0, Index steps) {
  Tape<T>& tape = TapeOf(gi);
  const Index rows = h0.rows(), hidden = h0.cols();
  CADP_CHECK(steps > 0 && gi.rows() == steps * rows && gi.cols() == 3 * hidden)
      << "GruRecurrence: gi [" << gi.rows() << "," << gi.cols() << "] for " << steps
      << " steps of h0 [" << rows << "," << hidden << "]";
  CADP_CHECK(w_hh.rows() == 3 * hidden && w_hh.cols() == hidden) << "GruRecurrence: w_hh shape";
  CADP_CHECK(b_hh.rows() == 1 && b_hh.cols() == 3 * hidden) << "GruRecurrence: b_hh shape";
  Var<T> out = tape.NewNode(&GruBackward<T>, {gi, w_hh, b_hh, h0});
  Node<T>& n = NodeOf(out);
  n.i[0] = steps;
  n.aux.resize(4);
  Mat<T>& gh = n.aux[0];
  Mat<T>& act = n.aux[1];
  gh.resize(steps * rows, 3 * hidden);
  act.resize(steps * rows, 3 * hidden);
  n.value.resize(steps * rows, hidden);
  const Mat<T>& giv = gi.value();
  const Mat<T>& w = w_hh.value();
  const Mat<T>& h0v = h0.value();
  const auto bias = b_hh.value().row(0);
  const Mat<T>& hs = n.value;
  for (Index t = 0; t < steps; ++t) {
    const auto hprev = t == 0 ? h0v.middleRows(0, rows) : hs.middleRows((t - 1) * rows, rows);
    auto ght = gh.middleRows(t * rows, rows);
    Product(ght, false, Op(hprev), true, Op(w), true);
    ght.rowwise() += bias;
    const auto git = giv.middleRows(t * rows, rows);
    auto a = act.middleRows(t * rows, rows);
    a.leftCols(2 * hidden).array() =
        (git.leftCols(2 * hidden).array() + ght.leftCols(2 * hidden).array()).logistic();
    a.rightCols(hidden).array() =
        (git.rightCols(hidden).array() + a.leftCols(hidden).array() * ght.rightCols(hidden).array())
            .tanh();
    const auto z = a.middleCols(hidden, hidden).array();
    const auto nn = a.rightCols(hidden).array();
    n.value.middleRows(t * rows, rows).array() = nn + z * (hprev.array() - nn);
  }
  tape.AddGemmFlops(steps * rows, 3 * hidden, hidden);
  return out;
}

#define CADP_NN_INSTANTIATE_GRU(T) \
  template Var<T> GruRecurrence(Var<T>, Var<T>, Var<T>, Var<T>, Index);

CADP_NN_INSTANTIATE_GRU(float)
CADP_NN_INSTANTIATE_GRU(double)

}  // namespace cadp::nn
