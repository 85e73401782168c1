// Private to core/nn: the helpers that more than one of the op files (ops_*.cc) use: a node's tape
// and node, the broadcasting of a binary op's second operand, and the one path of every GEMM.
// Callers include core/nn/ops.h; nothing here is part of the engine's API. Each ops_*.cc names
// what it takes from here with using-declarations, so its code calls TapeOf, not
// ops_internal::TapeOf. A helper that one file alone uses stays in that file.
#ifndef CADP_CORE_NN_OPS_INTERNAL_H_
#define CADP_CORE_NN_OPS_INTERNAL_H_

#include "core/nn/gemm.h"
#include "core/nn/tape.h"
#include "core/nn/tensor.h"
#include "core/util/logging.h"

namespace cadp::nn::ops_internal {

template <typename T>
using Mat = Matrix<T>;

// ---- Tape access ----

template <typename T>
Tape<T>& TapeOf(Var<T> v) {
  CADP_CHECK(v.valid()) << "an invalid Var";
  return *v.tape();
}

template <typename T>
Node<T>& NodeOf(Var<T> v) {
  return v.tape()->node(v.id());
}

// ---- Broadcasting (Add, Sub, Mul, Div, MulConst, MaskedSum, MaskedMean) ----

// How b is broadcast against a [R, C] operand.
enum Broadcast : Index { kSame = 0, kRow = 1, kCol = 2, kScalar = 3 };

inline Broadcast BroadcastKind(Index ar, Index ac, Index br, Index bc) {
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

// ---- The GEMM path ----
// Every matrix product but BatchMatMul's tiny per-group blocks goes through Gemm (core/nn/gemm.h),
// which picks the library (CADP_GEMM): the products (ops_products.cc) and the GRU's per-step
// recurrence (ops_gru.cc) call it through Product.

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

}  // namespace cadp::nn::ops_internal

#endif  // CADP_CORE_NN_OPS_INTERNAL_H_
