// The products: MatMul, MatMulNT, LinearOp (with its fused bias and ReLU) and BatchMatMul,
// forward and backward. Every one but BatchMatMul's tiny per-group blocks goes through Gemm
// (core/nn/gemm.h, via ops_internal.h's Product), which picks the library (CADP_GEMM).
#include <algorithm>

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

}  // namespace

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

#define CADP_NN_INSTANTIATE_PRODUCTS(T)                         \
  template Var<T> MatMul(Var<T>, Var<T>);                       \
  template Var<T> MatMulNT(Var<T>, Var<T>);                     \
  template Var<T> LinearOp(Var<T>, Var<T>, Var<T>, Activation); \
  template Var<T> BatchMatMul(Var<T>, Var<T>, Index);

CADP_NN_INSTANTIATE_PRODUCTS(float)
CADP_NN_INSTANTIATE_PRODUCTS(double)

}  // namespace cadp::nn
