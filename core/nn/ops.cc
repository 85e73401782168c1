#include "core/nn/ops.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/nn/gemm.h"
#include "core/util/logging.h"

namespace cadp::nn {
namespace {

template <typename T>
using Mat = Matrix<T>;

template <typename T>
Tape<T>& TapeOf(Var<T> v) {
  CADP_CHECK(v.valid()) << "an invalid Var";
  return *v.tape();
}

template <typename T>
Node<T>& NodeOf(Var<T> v) {
  return v.tape()->node(v.id());
}

// How b is broadcast against a [R, C] operand.
enum Broadcast : Index { kSame = 0, kRow = 1, kCol = 2, kScalar = 3 };

Broadcast BroadcastKind(Index ar, Index ac, Index br, Index bc) {
  if (br == ar && bc == ac) return kSame;
  if (br == 1 && bc == 1) return kScalar;
  if (br == 1 && bc == ac) return kRow;
  if (bc == 1 && br == ar) return kCol;
  CADP_CHECK(false) << "cannot broadcast [" << br << "," << bc << "] against [" << ar << "," << ac
                    << "]";
  return kSame;
}

// Writes b broadcast to [R, C] into *out.
template <typename T>
void Expand(const Mat<T>& b, Broadcast kind, Index rows, Index cols, Mat<T>* out) {
  switch (kind) {
    case kSame:
      *out = b;
      break;
    case kRow:
      out->resize(rows, cols);
      out->rowwise() = b.row(0);
      break;
    case kCol:
      out->resize(rows, cols);
      out->colwise() = b.col(0);
      break;
    case kScalar:
      out->setConstant(rows, cols, b(0, 0));
      break;
  }
}

// Adds the gradient g of the [R, C] result, reduced to b's shape, into b's gradient.
template <typename T>
void AccumulateReduced(Tape<T>& tape, int id, Broadcast kind, const Mat<T>& g) {
  switch (kind) {
    case kSame:
      tape.AccumulateGrad(id, g);
      break;
    case kRow:
      tape.AccumulateGrad(id, g.colwise().sum());
      break;
    case kCol:
      tape.AccumulateGrad(id, g.rowwise().sum());
      break;
    case kScalar:
      tape.AccumulateGrad(id, Mat<T>::Constant(1, 1, g.sum()));
      break;
  }
}

// ---- Products ----
// Every matrix product but BatchMatMul's tiny per-group blocks goes through Gemm (core/nn/gemm.h),
// which picks the library (CADP_GEMM).

// A row-major operand: data, its stored shape and row stride (a Matrix or a block of rows).
template <typename T>
struct Operand {
  const T* data;
  Index rows, cols, ld;
};

template <typename X>
auto Op(const X& x) {
  using T = typename X::Scalar;
  return Operand<T>{x.data(), x.rows(), x.cols(), x.outerStride()};
}

// dst (=|+=) op(a) op(b); dst a Matrix or a block of rows of one, already of the result's shape.
template <typename Dst, typename T>
void Product(Dst&& dst, bool trans_a, Operand<T> a, bool trans_b, Operand<T> b, bool overwrite) {
  const Index m = trans_a ? a.cols : a.rows, k = trans_a ? a.rows : a.cols;
  const Index n = trans_b ? b.rows : b.cols;
  CADP_CHECK(dst.rows() == m && dst.cols() == n && (trans_b ? b.cols : b.rows) == k)
      << "Product: shapes";
  Gemm<T>(trans_a, trans_b, m, n, k, a.data, a.ld, b.data, b.ld, overwrite ? T(0) : T(1),
          dst.data(), dst.outerStride());
}

// dst (=|+=) a op(b), in blocks of rows when a is tall: each block's output stays in cache
// between the product and `epilogue(first_row, count)` (the bias and activation), 5-10% faster
// on the learner's [11360, k] products.
template <typename T, typename Epilogue>
void TallProduct(Mat<T>& dst, const Mat<T>& a, const Mat<T>& b, bool trans_b, bool overwrite,
                 Epilogue epilogue) {
  constexpr Index kChunk = 2048;
  const Index rows = a.rows();
  const Index chunk = rows < 2 * kChunk ? rows : kChunk;
  for (Index r = 0; r < rows; r += chunk) {
    const Index n = std::min(chunk, rows - r);
    Product(dst.middleRows(r, n), false, Op(a.middleRows(r, n)), trans_b, Op(b), overwrite);
    epilogue(r, n);
  }
}

template <typename T>
void TallProduct(Mat<T>& dst, const Mat<T>& a, const Mat<T>& b, bool trans_b, bool overwrite) {
  TallProduct(dst, a, b, trans_b, overwrite, [](Index, Index) {});
}

template <typename T>
void MatMulBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& a = tape.value(n.in[0]);
  const Mat<T>& b = tape.value(n.in[1]);
  bool ow = false;
  if (tape.requires_grad(n.in[0])) {
    Mat<T>& ga = tape.GradFor(n.in[0], &ow);
    TallProduct(ga, n.grad, b, true, ow);
    tape.AddGemmFlops(a.rows(), a.cols(), b.cols());
  }
  if (tape.requires_grad(n.in[1])) {
    Mat<T>& gb = tape.GradFor(n.in[1], &ow);
    Product(gb, true, Op(a), false, Op(n.grad), ow);
    tape.AddGemmFlops(a.rows(), a.cols(), b.cols());
  }
}

// The backward of a x b^T for the result's gradient g.
template <typename T>
void MatMulNTBackwardWith(Tape<T>& tape, Node<T>& n, const Mat<T>& g) {
  const Mat<T>& a = tape.value(n.in[0]);
  const Mat<T>& b = tape.value(n.in[1]);
  bool ow = false;
  if (tape.requires_grad(n.in[0])) {
    Mat<T>& ga = tape.GradFor(n.in[0], &ow);
    TallProduct(ga, g, b, false, ow);
    tape.AddGemmFlops(a.rows(), a.cols(), b.rows());
  }
  if (tape.requires_grad(n.in[1])) {
    Mat<T>& gb = tape.GradFor(n.in[1], &ow);
    Product(gb, true, Op(g), false, Op(a), ow);
    tape.AddGemmFlops(a.rows(), a.cols(), b.rows());
  }
}

template <typename T>
void MatMulNTBackward(Tape<T>& tape, Node<T>& n) {
  MatMulNTBackwardWith(tape, n, n.grad);
}

// in = {x, w, bias?}; i[0] = 1 for a fused ReLU; aux[0] = the pre-activation gradient.
template <typename T>
void LinearBackward(Tape<T>& tape, Node<T>& n) {
  const bool has_bias = n.in.size() > 2 && tape.requires_grad(n.in[2]);
  if (n.i[0] == 0) {
    if (has_bias) tape.AccumulateGrad(n.in[2], n.grad.colwise().sum());
    MatMulNTBackwardWith(tape, n, n.grad);
    return;
  }
  // ReLU: dpre = g * (y > 0), with the bias gradient summed from the same cached rows.
  Mat<T>& dpre = n.aux[0];
  dpre.resize(n.grad.rows(), n.grad.cols());
  Mat<T>* gb = has_bias ? &tape.ZeroedGrad(n.in[2]) : nullptr;
  constexpr Index kChunk = 256;
  for (Index r = 0; r < dpre.rows(); r += kChunk) {
    const Index count = std::min(kChunk, dpre.rows() - r);
    dpre.middleRows(r, count).array() =
        n.grad.middleRows(r, count).array() *
        (n.value.middleRows(r, count).array() > T(0)).template cast<T>();
    if (gb != nullptr) *gb += dpre.middleRows(r, count).colwise().sum();
  }
  MatMulNTBackwardWith(tape, n, dpre);
}

template <typename T>
void BatchMatMulBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& a = tape.value(n.in[0]);
  const Mat<T>& b = tape.value(n.in[1]);
  const Index groups = n.i[0];
  const Index m = a.rows() / groups, k = a.cols(), cols = b.cols();
  if (tape.requires_grad(n.in[0])) {
    Mat<T>& ga = tape.ZeroedGrad(n.in[0]);
    for (Index g = 0; g < groups; ++g) {
      ga.middleRows(g * m, m).noalias() +=
          n.grad.middleRows(g * m, m) * b.middleRows(g * k, k).transpose();
    }
    tape.AddGemmFlops(groups * m, cols, k);
  }
  if (tape.requires_grad(n.in[1])) {
    Mat<T>& gb = tape.ZeroedGrad(n.in[1]);
    for (Index g = 0; g < groups; ++g) {
      gb.middleRows(g * k, k).noalias() +=
          a.middleRows(g * m, m).transpose() * n.grad.middleRows(g * m, m);
    }
    tape.AddGemmFlops(groups * m, cols, k);
  }
}

// ---- Elementwise ----

template <typename T>
void AddBackward(Tape<T>& tape, Node<T>& n) {
  if (tape.requires_grad(n.in[0])) tape.AccumulateGrad(n.in[0], n.grad);
  if (tape.requires_grad(n.in[1])) {
    AccumulateReduced(tape, n.in[1], static_cast<Broadcast>(n.i[0]), n.grad);
  }
}

template <typename T>
void SubBackward(Tape<T>& tape, Node<T>& n) {
  if (tape.requires_grad(n.in[0])) tape.AccumulateGrad(n.in[0], n.grad);
  if (tape.requires_grad(n.in[1])) {
    n.aux[1] = -n.grad;
    AccumulateReduced(tape, n.in[1], static_cast<Broadcast>(n.i[0]), n.aux[1]);
  }
}

// aux[0] = b expanded to a's shape.
template <typename T>
void MulBackward(Tape<T>& tape, Node<T>& n) {
  if (tape.requires_grad(n.in[0])) {
    tape.AccumulateGrad(n.in[0], (n.grad.array() * n.aux[0].array()).matrix());
  }
  if (tape.requires_grad(n.in[1])) {
    n.aux[1] = (n.grad.array() * tape.value(n.in[0]).array()).matrix();
    AccumulateReduced(tape, n.in[1], static_cast<Broadcast>(n.i[0]), n.aux[1]);
  }
}

// aux[0] = b expanded to a's shape.
template <typename T>
void DivBackward(Tape<T>& tape, Node<T>& n) {
  if (tape.requires_grad(n.in[0])) {
    tape.AccumulateGrad(n.in[0], (n.grad.array() / n.aux[0].array()).matrix());
  }
  if (tape.requires_grad(n.in[1])) {
    n.aux[1] = (-n.grad.array() * n.value.array() / n.aux[0].array()).matrix();
    AccumulateReduced(tape, n.in[1], static_cast<Broadcast>(n.i[0]), n.aux[1]);
  }
}

template <typename T>
void MulConstBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], (n.grad.array() * n.aux[0].array()).matrix());
}

template <typename T>
void AffineBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], n.grad * n.s[0]);
}

// Elementwise a (op) b with b broadcast to a's shape: aux[0] holds b expanded (the backward of
// Mul and Div reads it), aux[1] is backward scratch.
template <typename T, typename Fn>
Var<T> Binary(Var<T> a, Var<T> b, typename Node<T>::BackwardFn backward, Fn combine) {
  Tape<T>& tape = TapeOf(a);
  CADP_CHECK(b.tape() == &tape) << "operands on different tapes";
  const Mat<T>& av = a.value();
  const Mat<T>& bv = b.value();
  const Broadcast kind = BroadcastKind(av.rows(), av.cols(), bv.rows(), bv.cols());
  Var<T> out = tape.NewNode(backward, {a, b});
  Node<T>& n = NodeOf(out);
  n.i[0] = kind;
  n.aux.resize(2);
  Expand(bv, kind, av.rows(), av.cols(), &n.aux[0]);
  n.value = combine(av.array(), n.aux[0].array()).matrix();
  return out;
}

// ---- Unary ----

template <typename T>
void ReluBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0],
                      (n.grad.array() * (n.value.array() > T(0)).template cast<T>()).matrix());
}

template <typename T>
void EluBackward(Tape<T>& tape, Node<T>& n) {
  const auto& x = tape.value(n.in[0]).array();
  tape.AccumulateGrad(n.in[0],
                      (n.grad.array() * (x > T(0)).select(T(1), n.value.array() + T(1))).matrix());
}

template <typename T>
void TanhBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], (n.grad.array() * (T(1) - n.value.array().square())).matrix());
}

template <typename T>
void SigmoidBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0],
                      (n.grad.array() * n.value.array() * (T(1) - n.value.array())).matrix());
}

template <typename T>
void AbsBackward(Tape<T>& tape, Node<T>& n) {
  const auto& x = tape.value(n.in[0]).array();
  tape.AccumulateGrad(
      n.in[0],
      (n.grad.array() * ((x > T(0)).template cast<T>() - (x < T(0)).template cast<T>())).matrix());
}

template <typename T>
void ExpBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], (n.grad.array() * n.value.array()).matrix());
}

template <typename T>
void LogBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], (n.grad.array() / tape.value(n.in[0]).array()).matrix());
}

template <typename T>
void SquareBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], (n.grad.array() * tape.value(n.in[0]).array() * T(2)).matrix());
}

template <typename T>
void IdentityBackward(Tape<T>& tape, Node<T>& n) {
  tape.AccumulateGrad(n.in[0], n.grad);
}

template <typename T, typename Fn>
Var<T> Unary(Var<T> x, typename Node<T>::BackwardFn backward, Fn forward) {
  Tape<T>& tape = TapeOf(x);
  Var<T> out = tape.NewNode(backward, {x});
  Node<T>& n = NodeOf(out);
  forward(x.value(), &n.value);
  return out;
}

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

// ---- Shape ----

template <typename T>
void ConcatColsBackward(Tape<T>& tape, Node<T>& n) {
  Index offset = 0;
  for (int id : n.in) {
    const Index c = tape.value(id).cols();
    if (tape.requires_grad(id)) tape.AccumulateGrad(id, n.grad.middleCols(offset, c));
    offset += c;
  }
}

template <typename T>
void SliceColsBackward(Tape<T>& tape, Node<T>& n) {
  tape.ZeroedGrad(n.in[0]).middleCols(n.i[0], n.i[1]) += n.grad;
}

template <typename T>
void ConcatRowsBackward(Tape<T>& tape, Node<T>& n) {
  Index offset = 0;
  for (int id : n.in) {
    const Index r = tape.value(id).rows();
    if (tape.requires_grad(id)) tape.AccumulateGrad(id, n.grad.middleRows(offset, r));
    offset += r;
  }
}

template <typename T>
void SliceRowsBackward(Tape<T>& tape, Node<T>& n) {
  tape.ZeroedGrad(n.in[0]).middleRows(n.i[0], n.i[1]) += n.grad;
}

template <typename T>
void ReshapeBackward(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& x = tape.value(n.in[0]);
  tape.AccumulateGrad(n.in[0], AsMatrix(n.grad.data(), x.rows(), x.cols()));
}

// ---- Indexing and reductions ----

template <typename T>
void GatherRowsBackward(Tape<T>& tape, Node<T>& n) {
  Mat<T>& g = tape.ZeroedGrad(n.in[0]);
  for (size_t k = 0; k < n.idx.size(); ++k) g.row(n.idx[k]) += n.grad.row(k);
}

template <typename T>
void GatherColsBackward(Tape<T>& tape, Node<T>& n) {
  Mat<T>& g = tape.ZeroedGrad(n.in[0]);
  for (Index r = 0; r < g.rows(); ++r) g(r, n.idx[r]) += n.grad(r, 0);
}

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

// ---- Fused: GRU recurrence ----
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

// ---- Fused: attention ----
// The blocks are tiny (N x N per head, N <= ~30, E ~ 32), so the kernels walk rows with plain
// loops: dot products over the E contiguous features of a head, and axpy updates that the
// compiler vectorizes. No per-block Eigen expression overhead.

// Each helper and kernel takes the head size as a template argument kDim when it is one of the
// common sizes (8, 16, 32, 64: fully unrolled, vectorized loops), or 0 and the runtime size n.

template <int kDim, typename T>
T Dot(const T* a, const T* b, Index n) {
  if constexpr (kDim > 0) {
    using Vec = Eigen::Matrix<T, 1, kDim>;
    return Eigen::Map<const Vec>(a).dot(Eigen::Map<const Vec>(b));
  } else {
    using Vec = Eigen::Matrix<T, 1, Eigen::Dynamic>;
    return Eigen::Map<const Vec>(a, n).dot(Eigen::Map<const Vec>(b, n));
  }
}

// y[0..n) += alpha * x[0..n).
template <int kDim, typename T>
void Axpy(T alpha, const T* __restrict x, T* __restrict y, Index n) {
  const Index m = kDim > 0 ? kDim : n;
  for (Index e = 0; e < m; ++e) y[e] += alpha * x[e];
}

// out[0..n) = sum_j w[j] * rows[j * stride .. + n) for j < count, then stored into dst (assign
// when `assign`, else add).
template <int kDim, typename T>
void WeightedRowSum(const T* w, const T* rows, Index stride, Index count, Index n_dim, bool assign,
                    T* __restrict tmp, T* __restrict dst) {
  if constexpr (kDim > 0) {
    // The sum lives in registers (a 32-float head is two AVX-512 vectors).
    using Vec = Eigen::Matrix<T, 1, kDim>;
    Vec acc = Vec::Zero();
    for (Index j = 0; j < count; ++j)
      acc.noalias() += w[j] * Eigen::Map<const Vec>(rows + j * stride);
    Eigen::Map<Vec> out(dst);
    if (assign) {
      out = acc;
    } else {
      out += acc;
    }
  } else {
    const Index n = n_dim;
    for (Index e = 0; e < n; ++e) tmp[e] = 0;
    for (Index j = 0; j < count; ++j) {
      if (w[j] != T(0)) Axpy<kDim>(w[j], rows + j * stride, tmp, n);
    }
    if (assign) {
      for (Index e = 0; e < n; ++e) dst[e] = tmp[e];
    } else {
      for (Index e = 0; e < n; ++e) dst[e] += tmp[e];
    }
  }
}

// AttentionWeights: in = {q, k}; i = {group, heads, head_dim}; s[0] = scale;
// aux[0] = dL of one block [group, group] and its transpose, aux[1] = a row scratch.
template <int kDim, typename T>
void AttentionWeightsBackwardImpl(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& q = tape.value(n.in[0]);
  const Mat<T>& k = tape.value(n.in[1]);
  const Index group = n.i[0], heads = n.i[1], dim = kDim > 0 ? kDim : n.i[2];
  const Index groups = q.rows() / group, width = q.cols();
  const T scale = n.s[0];
  const bool need_q = tape.requires_grad(n.in[0]);
  const bool need_k = tape.requires_grad(n.in[1]);
  bool q_ow = false, k_ow = false;
  T* gq = need_q ? tape.GradFor(n.in[0], &q_ow).data() : nullptr;
  T* gk = need_k ? tape.GradFor(n.in[1], &k_ow).data() : nullptr;
  n.aux[0].resize(2, group * group);
  n.aux[1].resize(1, dim);
  T* dl = n.aux[0].data();                   // dl[i * group + j]
  T* dlt = n.aux[0].data() + group * group;  // dlt[j * group + i]
  T* tmp = n.aux[1].data();
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      const Index base = g * group * width + h * dim;  // offset of (row g*group, head h)
      // Softmax backward, times the logit scale.
      for (Index i = 0; i < group; ++i) {
        const Index row = (g * heads + h) * group + i;
        const T* c = n.value.data() + row * group;
        const T* dc = n.grad.data() + row * group;
        T dot = 0;
        for (Index j = 0; j < group; ++j) dot += c[j] * dc[j];
        for (Index j = 0; j < group; ++j) {
          const T d = c[j] * (dc[j] - dot) * scale;
          dl[i * group + j] = d;
          dlt[j * group + i] = d;
        }
      }
      for (Index i = 0; i < group; ++i) {
        const Index off = base + i * width;
        // dq_i = sum_j dl_ij k_j; dk_i = sum_j dl_ji q_j.
        if (need_q)
          WeightedRowSum<kDim>(dl + i * group, k.data() + base, width, group, dim, q_ow, tmp,
                               gq + off);
        if (need_k)
          WeightedRowSum<kDim>(dlt + i * group, q.data() + base, width, group, dim, k_ow, tmp,
                               gk + off);
      }
    }
  }
  tape.AddGemmFlops(groups * heads * group, dim, group * ((need_q ? 1 : 0) + (need_k ? 1 : 0)));
}

// AttentionApply: in = {c, v}; i = {group, heads, head_dim}; aux[0] = c^T of one block,
// aux[1] = a row scratch.
template <int kDim, typename T>
void AttentionApplyBackwardImpl(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& c = tape.value(n.in[0]);
  const Mat<T>& v = tape.value(n.in[1]);
  const Index group = n.i[0], heads = n.i[1], dim = kDim > 0 ? kDim : n.i[2];
  const Index groups = v.rows() / group, width = v.cols();
  const bool need_c = tape.requires_grad(n.in[0]);
  const bool need_v = tape.requires_grad(n.in[1]);
  bool c_ow = false, v_ow = false;
  T* gc = need_c ? tape.GradFor(n.in[0], &c_ow).data() : nullptr;
  T* gv = need_v ? tape.GradFor(n.in[1], &v_ow).data() : nullptr;
  n.aux[0].resize(1, group * group);
  n.aux[1].resize(1, dim);
  T* ct = n.aux[0].data();
  T* tmp = n.aux[1].data();
  const T* dz = n.grad.data();
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      const Index base = g * group * width + h * dim;
      const T* cb = c.data() + (g * heads + h) * group * group;
      if (need_c) {
        // dc_ij = dz_i . v_j
        for (Index i = 0; i < group; ++i) {
          T* gci = gc + ((g * heads + h) * group + i) * group;
          const T* dzi = dz + base + i * width;
          for (Index j = 0; j < group; ++j) {
            const T d = Dot<kDim>(dzi, v.data() + base + j * width, dim);
            gci[j] = c_ow ? d : gci[j] + d;
          }
        }
      }
      if (need_v) {
        // dv_j = sum_i c_ij dz_i
        for (Index i = 0; i < group; ++i) {
          for (Index j = 0; j < group; ++j) ct[j * group + i] = cb[i * group + j];
        }
        for (Index j = 0; j < group; ++j) {
          WeightedRowSum<kDim>(ct + j * group, dz + base, width, group, dim, v_ow, tmp,
                               gv + base + j * width);
        }
      }
    }
  }
  tape.AddGemmFlops(groups * heads * group, dim, group * ((need_c ? 1 : 0) + (need_v ? 1 : 0)));
}

// Calls fn<kDim>(args...) with the head size `dim` as a template argument when it is common.
#define CADP_NN_DISPATCH_HEAD_DIM(dim, fn, ...) \
  switch (dim) {                                \
    case 8:                                     \
      fn<8>(__VA_ARGS__);                       \
      break;                                    \
    case 16:                                    \
      fn<16>(__VA_ARGS__);                      \
      break;                                    \
    case 32:                                    \
      fn<32>(__VA_ARGS__);                      \
      break;                                    \
    case 64:                                    \
      fn<64>(__VA_ARGS__);                      \
      break;                                    \
    default:                                    \
      fn<0>(__VA_ARGS__);                       \
  }

template <typename T>
void AttentionWeightsBackward(Tape<T>& tape, Node<T>& n) {
  CADP_NN_DISPATCH_HEAD_DIM(n.i[2], AttentionWeightsBackwardImpl, tape, n);
}

template <typename T>
void AttentionApplyBackward(Tape<T>& tape, Node<T>& n) {
  CADP_NN_DISPATCH_HEAD_DIM(n.i[2], AttentionApplyBackwardImpl, tape, n);
}

// Forward loops: c [G*heads*group, group] from q, k; z [G*group, heads*dim] from c, v.
template <int kDim, typename T>
void AttentionWeightsForwardImpl(const Mat<T>& qv, const Mat<T>& kv, Index group, Index heads,
                                 Index dim_runtime, T scale, const Mat<T>* key_mask, Mat<T>* out) {
  const Index dim = kDim > 0 ? kDim : dim_runtime;
  const Index width = qv.cols(), groups = qv.rows() / group;
  constexpr T kNegInf = -std::numeric_limits<T>::infinity();
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      const Index base = g * group * width + h * dim;
      for (Index i = 0; i < group; ++i) {
        T* c = out->data() + ((g * heads + h) * group + i) * group;
        const T* qi = qv.data() + base + i * width;
        T max = kNegInf;
        for (Index j = 0; j < group; ++j) {
          const bool keep = key_mask == nullptr || i == j || (*key_mask)(g * group + j, 0) != T(0);
          c[j] = keep ? Dot<kDim>(qi, kv.data() + base + j * width, dim) * scale : kNegInf;
          max = std::max(max, c[j]);
        }
        T total = 0;
        for (Index j = 0; j < group; ++j) {
          c[j] = std::exp(c[j] - max);
          total += c[j];
        }
        const T inv = T(1) / total;
        for (Index j = 0; j < group; ++j) c[j] *= inv;
      }
    }
  }
}

template <int kDim, typename T>
void AttentionApplyForwardImpl(const Mat<T>& cv, const Mat<T>& vv, Index group, Index heads,
                               Index dim_runtime, Mat<T>* out) {
  const Index dim = kDim > 0 ? kDim : dim_runtime;
  const Index width = vv.cols(), groups = vv.rows() / group;
  out->setZero();
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      const Index base = g * group * width + h * dim;
      for (Index i = 0; i < group; ++i) {
        const T* ci = cv.data() + ((g * heads + h) * group + i) * group;
        T* zi = out->data() + base + i * width;
        for (Index j = 0; j < group; ++j) {
          Axpy<kDim>(ci[j], vv.data() + base + j * width, zi, dim);
        }
      }
    }
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Forward definitions.

template <typename T>
Var<T> MatMul(Var<T> a, Var<T> b) {
  Tape<T>& tape = TapeOf(a);
  CADP_CHECK(a.cols() == b.rows())
      << "MatMul [" << a.rows() << "," << a.cols() << "] x [" << b.rows() << "," << b.cols() << "]";
  Var<T> out = tape.NewNode(&MatMulBackward<T>, {a, b});
  Mat<T>& y = NodeOf(out).value;
  y.resize(a.rows(), b.cols());
  TallProduct(y, a.value(), b.value(), false, true);
  tape.AddGemmFlops(a.rows(), b.cols(), a.cols());
  return out;
}

template <typename T>
Var<T> MatMulNT(Var<T> a, Var<T> b) {
  Tape<T>& tape = TapeOf(a);
  CADP_CHECK(a.cols() == b.cols()) << "MatMulNT [" << a.rows() << "," << a.cols() << "] x ["
                                   << b.rows() << "," << b.cols() << "]^T";
  Var<T> out = tape.NewNode(&MatMulNTBackward<T>, {a, b});
  Mat<T>& y = NodeOf(out).value;
  y.resize(a.rows(), b.rows());
  TallProduct(y, a.value(), b.value(), true, true);
  tape.AddGemmFlops(a.rows(), b.rows(), a.cols());
  return out;
}

template <typename T>
Var<T> LinearOp(Var<T> x, Var<T> w, Var<T> bias, Activation act) {
  Tape<T>& tape = TapeOf(x);
  CADP_CHECK(x.cols() == w.cols()) << "Linear: input has " << x.cols() << " features, weight ["
                                   << w.rows() << "," << w.cols() << "]";
  if (bias.valid()) {
    CADP_CHECK(bias.rows() == 1 && bias.cols() == w.rows()) << "Linear: bias shape";
  }
  Var<T> out = bias.valid() ? tape.NewNode(&LinearBackward<T>, {x, w, bias})
                            : tape.NewNode(&LinearBackward<T>, {x, w});
  Node<T>& n = NodeOf(out);
  const bool relu = act == Activation::kRelu;
  n.i[0] = relu ? 1 : 0;
  n.aux.resize(1);
  Mat<T>& y = n.value;
  y.resize(x.rows(), w.rows());
  const Mat<T>* b = bias.valid() ? &bias.value() : nullptr;
  TallProduct(y, x.value(), w.value(), true, true, [&](Index r, Index count) {
    auto block = y.middleRows(r, count);
    if (b != nullptr && relu) {
      block = (block.rowwise() + b->row(0)).cwiseMax(T(0));
    } else if (b != nullptr) {
      block.rowwise() += b->row(0);
    } else if (relu) {
      block = block.cwiseMax(T(0));
    }
  });
  tape.AddGemmFlops(x.rows(), w.rows(), x.cols());
  return out;
}

template <typename T>
Var<T> BatchMatMul(Var<T> a, Var<T> b, Index groups) {
  Tape<T>& tape = TapeOf(a);
  CADP_CHECK(groups > 0 && a.rows() % groups == 0 && b.rows() % groups == 0 &&
             b.rows() / groups == a.cols())
      << "BatchMatMul: [" << a.rows() << "," << a.cols() << "] x [" << b.rows() << "," << b.cols()
      << "] in " << groups << " groups";
  const Index m = a.rows() / groups, k = a.cols();
  Var<T> out = tape.NewNode(&BatchMatMulBackward<T>, {a, b});
  Node<T>& n = NodeOf(out);
  n.i[0] = groups;
  n.value.resize(a.rows(), b.cols());
  const Mat<T>& av = a.value();
  const Mat<T>& bv = b.value();
  for (Index g = 0; g < groups; ++g) {
    n.value.middleRows(g * m, m).noalias() = av.middleRows(g * m, m) * bv.middleRows(g * k, k);
  }
  tape.AddGemmFlops(a.rows(), b.cols(), k);
  return out;
}

template <typename T>
Var<T> Add(Var<T> a, Var<T> b) {
  return Binary(a, b, &AddBackward<T>, [](const auto& x, const auto& y) { return x + y; });
}

template <typename T>
Var<T> Sub(Var<T> a, Var<T> b) {
  return Binary(a, b, &SubBackward<T>, [](const auto& x, const auto& y) { return x - y; });
}

template <typename T>
Var<T> Mul(Var<T> a, Var<T> b) {
  return Binary(a, b, &MulBackward<T>, [](const auto& x, const auto& y) { return x * y; });
}

template <typename T>
Var<T> Div(Var<T> a, Var<T> b) {
  return Binary(a, b, &DivBackward<T>, [](const auto& x, const auto& y) { return x / y; });
}

template <typename T>
Var<T> MulConst(Var<T> x, const Matrix<T>& mask) {
  Tape<T>& tape = TapeOf(x);
  const Broadcast kind = BroadcastKind(x.rows(), x.cols(), mask.rows(), mask.cols());
  Var<T> out = tape.NewNode(&MulConstBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.aux.resize(1);
  Expand(mask, kind, x.rows(), x.cols(), &n.aux[0]);
  n.value = (x.value().array() * n.aux[0].array()).matrix();
  return out;
}

template <typename T>
Var<T> Affine(Var<T> x, T scale, T shift) {
  Var<T> out = Unary(x, &AffineBackward<T>, [&](const Mat<T>& v, Mat<T>* y) {
    *y = (v.array() * scale + shift).matrix();
  });
  NodeOf(out).s[0] = scale;
  return out;
}

template <typename T>
Var<T> Relu(Var<T> x) {
  return Unary(x, &ReluBackward<T>, [](const Mat<T>& v, Mat<T>* y) { *y = v.cwiseMax(T(0)); });
}

template <typename T>
Var<T> Elu(Var<T> x) {
  return Unary(x, &EluBackward<T>, [](const Mat<T>& v, Mat<T>* y) {
    *y = (v.array() > T(0)).select(v.array(), v.array().exp() - T(1)).matrix();
  });
}

template <typename T>
Var<T> Tanh(Var<T> x) {
  return Unary(x, &TanhBackward<T>,
               [](const Mat<T>& v, Mat<T>* y) { *y = v.array().tanh().matrix(); });
}

template <typename T>
Var<T> Sigmoid(Var<T> x) {
  return Unary(x, &SigmoidBackward<T>,
               [](const Mat<T>& v, Mat<T>* y) { *y = v.array().logistic().matrix(); });
}

template <typename T>
Var<T> Abs(Var<T> x) {
  return Unary(x, &AbsBackward<T>, [](const Mat<T>& v, Mat<T>* y) { *y = v.cwiseAbs(); });
}

template <typename T>
Var<T> Exp(Var<T> x) {
  return Unary(x, &ExpBackward<T>,
               [](const Mat<T>& v, Mat<T>* y) { *y = v.array().exp().matrix(); });
}

template <typename T>
Var<T> Log(Var<T> x) {
  return Unary(x, &LogBackward<T>,
               [](const Mat<T>& v, Mat<T>* y) { *y = v.array().log().matrix(); });
}

template <typename T>
Var<T> Square(Var<T> x) {
  return Unary(x, &SquareBackward<T>,
               [](const Mat<T>& v, Mat<T>* y) { *y = v.array().square().matrix(); });
}

template <typename T>
Var<T> StopGradient(Var<T> x) {
  Tape<T>& tape = TapeOf(x);
  Var<T> out = tape.NewNode(nullptr, {x});
  NodeOf(out).ext_value = &tape.value(x.id());
  return out;
}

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

template <typename T>
Var<T> ConcatCols(const std::vector<Var<T>>& parts) {
  CADP_CHECK(!parts.empty()) << "ConcatCols of nothing";
  Tape<T>& tape = TapeOf(parts[0]);
  const Index rows = parts[0].rows();
  Index cols = 0;
  for (const Var<T>& p : parts) {
    CADP_CHECK(p.rows() == rows) << "ConcatCols: row counts differ";
    cols += p.cols();
  }
  Var<T> out = tape.NewNode(&ConcatColsBackward<T>, parts);
  Mat<T>& y = NodeOf(out).value;
  y.resize(rows, cols);
  Index offset = 0;
  for (const Var<T>& p : parts) {
    y.middleCols(offset, p.cols()) = p.value();
    offset += p.cols();
  }
  return out;
}

template <typename T>
Var<T> SliceCols(Var<T> x, Index start, Index count) {
  CADP_CHECK(start >= 0 && count >= 0 && start + count <= x.cols()) << "SliceCols out of range";
  Var<T> out = TapeOf(x).NewNode(&SliceColsBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.i[0] = start;
  n.i[1] = count;
  n.value = x.value().middleCols(start, count);
  return out;
}

template <typename T>
Var<T> ConcatRows(const std::vector<Var<T>>& parts) {
  CADP_CHECK(!parts.empty()) << "ConcatRows of nothing";
  Tape<T>& tape = TapeOf(parts[0]);
  const Index cols = parts[0].cols();
  Index rows = 0;
  for (const Var<T>& p : parts) {
    CADP_CHECK(p.cols() == cols) << "ConcatRows: column counts differ";
    rows += p.rows();
  }
  Var<T> out = tape.NewNode(&ConcatRowsBackward<T>, parts);
  Mat<T>& y = NodeOf(out).value;
  y.resize(rows, cols);
  Index offset = 0;
  for (const Var<T>& p : parts) {
    y.middleRows(offset, p.rows()) = p.value();
    offset += p.rows();
  }
  return out;
}

template <typename T>
Var<T> SliceRows(Var<T> x, Index start, Index count) {
  CADP_CHECK(start >= 0 && count >= 0 && start + count <= x.rows()) << "SliceRows out of range";
  Var<T> out = TapeOf(x).NewNode(&SliceRowsBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  n.i[0] = start;
  n.i[1] = count;
  n.value = x.value().middleRows(start, count);
  return out;
}

template <typename T>
Var<T> Reshape(Var<T> x, Index rows, Index cols) {
  CADP_CHECK(rows * cols == x.value().size())
      << "Reshape to [" << rows << "," << cols << "] of " << x.value().size() << " elements";
  Var<T> out = TapeOf(x).NewNode(&ReshapeBackward<T>, {x});
  NodeOf(out).value = AsMatrix(x.value().data(), rows, cols);
  return out;
}

template <typename T>
Var<T> GatherRows(Var<T> x, const std::vector<int>& index) {
  Var<T> out = TapeOf(x).NewNode(&GatherRowsBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  const Mat<T>& xv = x.value();
  n.value.resize(static_cast<Index>(index.size()), xv.cols());
  n.idx.assign(index.begin(), index.end());
  for (size_t k = 0; k < index.size(); ++k) {
    CADP_CHECK(index[k] >= 0 && index[k] < xv.rows()) << "GatherRows: index out of range";
    n.value.row(k) = xv.row(index[k]);
  }
  return out;
}

template <typename T>
Var<T> GatherCols(Var<T> x, const std::vector<int>& index) {
  CADP_CHECK(static_cast<Index>(index.size()) == x.rows()) << "GatherCols: one index per row";
  Var<T> out = TapeOf(x).NewNode(&GatherColsBackward<T>, {x});
  Node<T>& n = NodeOf(out);
  const Mat<T>& xv = x.value();
  n.value.resize(xv.rows(), 1);
  n.idx.assign(index.begin(), index.end());
  for (Index r = 0; r < xv.rows(); ++r) {
    CADP_CHECK(index[r] >= 0 && index[r] < xv.cols()) << "GatherCols: index out of range";
    n.value(r, 0) = xv(r, index[r]);
  }
  return out;
}

template <typename T>
std::vector<int> MaskedArgmaxCols(const Matrix<T>& x, const Matrix<T>& avail) {
  CADP_CHECK(avail.rows() == x.rows() && avail.cols() == x.cols()) << "avail shape";
  std::vector<int> out(x.rows(), -1);
  for (Index r = 0; r < x.rows(); ++r) {
    T best = -std::numeric_limits<T>::infinity();
    for (Index c = 0; c < x.cols(); ++c) {
      if (avail(r, c) != T(0) && (out[r] < 0 || x(r, c) > best)) {
        best = x(r, c);
        out[r] = static_cast<int>(c);
      }
    }
    CADP_CHECK(out[r] >= 0) << "MaskedArgmaxCols: row " << r << " has no available column";
  }
  return out;
}

template <typename T>
Var<T> MaskedMaxCols(Var<T> x, const Matrix<T>& avail) {
  return GatherCols(x, MaskedArgmaxCols(x.value(), avail));
}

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

template <typename T>
Var<T> AttentionWeights(Var<T> q, Var<T> k, Index group, Index heads, T scale,
                        const Matrix<T>* key_mask) {
  Tape<T>& tape = TapeOf(q);
  CADP_CHECK(q.rows() == k.rows() && q.cols() == k.cols()) << "AttentionWeights: q, k shapes";
  CADP_CHECK(group > 0 && q.rows() % group == 0 && heads > 0 && q.cols() % heads == 0)
      << "AttentionWeights: " << q.rows() << " rows in groups of " << group << ", " << q.cols()
      << " columns in " << heads << " heads";
  const Index groups = q.rows() / group, dim = q.cols() / heads;
  if (key_mask != nullptr) {
    CADP_CHECK(key_mask->rows() == q.rows() && key_mask->cols() == 1) << "key_mask shape";
  }
  Var<T> out = tape.NewNode(&AttentionWeightsBackward<T>, {q, k});
  Node<T>& n = NodeOf(out);
  n.i[0] = group;
  n.i[1] = heads;
  n.i[2] = dim;
  n.s[0] = scale;
  n.aux.resize(2);
  n.value.resize(groups * heads * group, group);
  CADP_NN_DISPATCH_HEAD_DIM(dim, AttentionWeightsForwardImpl, q.value(), k.value(), group, heads,
                            dim, scale, key_mask, &n.value);
  tape.AddGemmFlops(groups * heads * group, group, dim);
  return out;
}

template <typename T>
Var<T> AttentionApply(Var<T> c, Var<T> v, Index group, Index heads) {
  Tape<T>& tape = TapeOf(c);
  CADP_CHECK(group > 0 && v.rows() % group == 0 && heads > 0 && v.cols() % heads == 0 &&
             c.rows() == v.rows() * heads && c.cols() == group)
      << "AttentionApply: c [" << c.rows() << "," << c.cols() << "], v [" << v.rows() << ","
      << v.cols() << "], group " << group << ", heads " << heads;
  const Index groups = v.rows() / group, dim = v.cols() / heads;
  Var<T> out = tape.NewNode(&AttentionApplyBackward<T>, {c, v});
  Node<T>& n = NodeOf(out);
  n.aux.resize(2);
  n.i[0] = group;
  n.i[1] = heads;
  n.i[2] = dim;
  n.value.resize(v.rows(), v.cols());
  CADP_NN_DISPATCH_HEAD_DIM(dim, AttentionApplyForwardImpl, c.value(), v.value(), group, heads, dim,
                            &n.value);
  tape.AddGemmFlops(groups * heads * group, dim, group);
  return out;
}

#define CADP_NN_INSTANTIATE_OPS(T)                                                     \
  template Var<T> MatMul(Var<T>, Var<T>);                                              \
  template Var<T> MatMulNT(Var<T>, Var<T>);                                            \
  template Var<T> LinearOp(Var<T>, Var<T>, Var<T>, Activation);                        \
  template Var<T> BatchMatMul(Var<T>, Var<T>, Index);                                  \
  template Var<T> Add(Var<T>, Var<T>);                                                 \
  template Var<T> Sub(Var<T>, Var<T>);                                                 \
  template Var<T> Mul(Var<T>, Var<T>);                                                 \
  template Var<T> Div(Var<T>, Var<T>);                                                 \
  template Var<T> Affine(Var<T>, T, T);                                                \
  template Var<T> MulConst(Var<T>, const Matrix<T>&);                                  \
  template Var<T> Relu(Var<T>);                                                        \
  template Var<T> Elu(Var<T>);                                                         \
  template Var<T> Tanh(Var<T>);                                                        \
  template Var<T> Sigmoid(Var<T>);                                                     \
  template Var<T> Abs(Var<T>);                                                         \
  template Var<T> Exp(Var<T>);                                                         \
  template Var<T> Log(Var<T>);                                                         \
  template Var<T> Square(Var<T>);                                                      \
  template Var<T> StopGradient(Var<T>);                                                \
  template Var<T> Softmax(Var<T>);                                                     \
  template Var<T> LogSoftmax(Var<T>);                                                  \
  template Var<T> LayerNormRows(Var<T>, Var<T>, Var<T>, T);                            \
  template Var<T> ConcatCols(const std::vector<Var<T>>&);                              \
  template Var<T> SliceCols(Var<T>, Index, Index);                                     \
  template Var<T> ConcatRows(const std::vector<Var<T>>&);                              \
  template Var<T> SliceRows(Var<T>, Index, Index);                                     \
  template Var<T> Reshape(Var<T>, Index, Index);                                       \
  template Var<T> GatherCols(Var<T>, const std::vector<int>&);                         \
  template Var<T> GatherRows(Var<T>, const std::vector<int>&);                         \
  template Var<T> MaskedMaxCols(Var<T>, const Matrix<T>&);                             \
  template std::vector<int> MaskedArgmaxCols(const Matrix<T>&, const Matrix<T>&);      \
  template Var<T> Sum(Var<T>);                                                         \
  template Var<T> Mean(Var<T>);                                                        \
  template Var<T> SumCols(Var<T>);                                                     \
  template Var<T> SumRows(Var<T>);                                                     \
  template Var<T> MaskedSum(Var<T>, const Matrix<T>&);                                 \
  template Var<T> MaskedMean(Var<T>, const Matrix<T>&);                                \
  template Var<T> MseLoss(Var<T>, Var<T>);                                             \
  template Var<T> CrossEntropyOneHot(Var<T>, const std::vector<int>&);                 \
  template Var<T> GruRecurrence(Var<T>, Var<T>, Var<T>, Var<T>, Index);                \
  template Var<T> AttentionWeights(Var<T>, Var<T>, Index, Index, T, const Matrix<T>*); \
  template Var<T> AttentionApply(Var<T>, Var<T>, Index, Index);

CADP_NN_INSTANTIATE_OPS(float)
CADP_NN_INSTANTIATE_OPS(double)

}  // namespace cadp::nn
