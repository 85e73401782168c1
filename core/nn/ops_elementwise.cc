// Elementwise ops: the binary ones with b broadcast (Add, Sub, Mul, Div, MulConst), Affine, and
// the unary activations and functions (Relu ... Square, StopGradient).
#include "core/nn/ops.h"
#include "core/nn/ops_internal.h"
#include "core/util/logging.h"

namespace cadp::nn {
namespace {

using ops_internal::AccumulateReduced;
using ops_internal::Broadcast;
using ops_internal::BroadcastKind;
using ops_internal::Expand;
using ops_internal::Mat;
using ops_internal::NodeOf;
using ops_internal::TapeOf;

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

}  // namespace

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

#define CADP_NN_INSTANTIATE_ELEMENTWISE(T)            \
  template Var<T> Add(Var<T>, Var<T>);                \
  template Var<T> Sub(Var<T>, Var<T>);                \
  template Var<T> Mul(Var<T>, Var<T>);                \
  template Var<T> Div(Var<T>, Var<T>);                \
  template Var<T> Affine(Var<T>, T, T);               \
  template Var<T> MulConst(Var<T>, const Matrix<T>&); \
  template Var<T> Relu(Var<T>);                       \
  template Var<T> Elu(Var<T>);                        \
  template Var<T> Tanh(Var<T>);                       \
  template Var<T> Sigmoid(Var<T>);                    \
  template Var<T> Abs(Var<T>);                        \
  template Var<T> Exp(Var<T>);                        \
  template Var<T> Log(Var<T>);                        \
  template Var<T> Square(Var<T>);                     \
  template Var<T> StopGradient(Var<T>);

CADP_NN_INSTANTIATE_ELEMENTWISE(float)
CADP_NN_INSTANTIATE_ELEMENTWISE(double)

}  // namespace cadp::nn
