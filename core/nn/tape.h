// Tape: a reverse-mode automatic-differentiation tape over Matrix<T> values.
//
// Every op (core/nn/ops.h) appends one node holding its value, the ids of its inputs and a plain
// function pointer to its backward; Backward(loss) walks the nodes in reverse and accumulates
// gradients into the inputs and, for parameter leaves, into Parameter::grad. There is no global
// state: a tape is an ordinary object, and several tapes may exist side by side.
//
// Reuse: Reset() forgets the nodes but keeps their storage. When the next pass records the same
// sequence of shapes (a learner step after the first), every value, gradient and saved buffer is
// written into the memory of the previous pass: no allocation by the engine once warmed up.
//
// Var<T> is a small handle (tape pointer + node id), valid until the tape's next Reset().
//
// Not thread-safe: one tape per thread. Parameters bound with Param() must outlive the pass.
//
// Example:
//   cadp::nn::Tape<float> tape;
//   for (int step = 0; step < n; ++step) {
//     tape.Reset();
//     auto x = tape.Input(batch);                     // constant leaf, copied
//     auto y = cadp::nn::Relu(fc1.Forward(tape, x));  // layers bind their parameters
//     auto loss = cadp::nn::Mean(cadp::nn::Square(y));
//     cadp::nn::ZeroGrad(params);
//     tape.Backward(loss);                            // fills fc1's Parameter::grad
//     adam.Step();
//   }
#ifndef CADP_CORE_NN_TAPE_H_
#define CADP_CORE_NN_TAPE_H_

#include <array>
#include <initializer_list>
#include <memory>
#include <vector>

#include "core/nn/parameter.h"
#include "core/nn/tensor.h"

namespace cadp::nn {

template <typename T>
class Tape;

template <typename T>
class Var {
 public:
  Var() = default;
  Var(Tape<T>* tape, int id) : tape_(tape), id_(id) {}

  bool valid() const { return tape_ != nullptr; }
  Tape<T>* tape() const { return tape_; }
  int id() const { return id_; }
  const Matrix<T>& value() const;
  // The gradient of the last Backward's output with respect to this value (zeros if none flowed).
  const Matrix<T>& grad() const;
  Index rows() const { return value().rows(); }
  Index cols() const { return value().cols(); }

 private:
  Tape<T>* tape_ = nullptr;
  int id_ = -1;
};

// One recorded op. Public so that ops can be written outside the tape; users never touch it.
template <typename T>
struct Node {
  using BackwardFn = void (*)(Tape<T>& tape, Node& node);

  BackwardFn backward = nullptr;
  std::vector<int> in;                   // input node ids
  Matrix<T> value;                       // own value (unless ext_value)
  Matrix<T> grad;                        // own gradient (unless ext_grad)
  const Matrix<T>* ext_value = nullptr;  // value held elsewhere (parameter, InputRef, view)
  Matrix<T>* ext_grad = nullptr;         // gradient accumulates there (parameter leaves)
  std::vector<Matrix<T>> aux;            // buffers saved by forward for backward
  std::vector<int> idx;                  // integer side data (gather indices, argmax)
  std::array<T, 4> s{};                  // scalar arguments
  std::array<Index, 4> i{};              // integer arguments
  bool requires_grad = false;
  bool grad_ready = false;  // grad holds this backward's (partial) sum

  const Matrix<T>& val() const { return ext_value ? *ext_value : value; }
};

template <typename T>
class Tape {
 public:
  using Mat = Matrix<T>;

  Tape() = default;
  Tape(const Tape&) = delete;
  Tape& operator=(const Tape&) = delete;

  // Forgets all nodes; keeps their buffers for the next pass. Invalidates every Var.
  void Reset();

  // A constant leaf holding a copy of `value`.
  template <typename Derived>
  Var<T> Input(const Eigen::MatrixBase<Derived>& value) {
    Var<T> v = NewNode(nullptr, {});
    node(v.id()).value = value;
    return v;
  }
  // A constant leaf that reads *value without copying; *value must not change or move before
  // the pass (and its Backward) is over.
  Var<T> InputRef(const Mat* value);
  // A leaf bound to a trainable parameter: reads p->value in place; Backward adds into p->grad
  // (when gradients are enabled).
  Var<T> Param(Parameter<T>* p);

  // Backpropagates from `loss`, a 1x1 value, with seed 1.
  void Backward(Var<T> loss);
  // Backpropagates from any value with the given seed gradient (same shape).
  void Backward(Var<T> out, const Mat& seed);

  // With gradients disabled (acting, target networks) no node requires a gradient and fused ops
  // skip saving what only backward needs. Default enabled. Takes effect for nodes recorded later.
  void set_grad_enabled(bool enabled) { grad_enabled_ = enabled; }
  bool grad_enabled() const { return grad_enabled_; }

  int size() const { return size_; }
  // Floating-point operations of the matrix products recorded since Reset (forward and backward),
  // counted as 2*m*n*k per product; the benchmarks divide by it.
  double gemm_flops() const { return gemm_flops_; }
  void AddGemmFlops(Index m, Index n, Index k) {
    gemm_flops_ += 2.0 * static_cast<double>(m) * static_cast<double>(n) * static_cast<double>(k);
  }

  // ---- For op implementations (core/nn/ops_*.cc) ----
  // Appends a node whose requires_grad is the OR of its inputs' (and grad_enabled()).
  Var<T> NewNode(typename Node<T>::BackwardFn backward, std::initializer_list<Var<T>> inputs);
  Var<T> NewNode(typename Node<T>::BackwardFn backward, const std::vector<Var<T>>& inputs);
  Node<T>& node(int id) { return *nodes_[id]; }
  const Node<T>& node(int id) const { return *nodes_[id]; }
  const Mat& value(int id) const { return nodes_[id]->val(); }
  bool requires_grad(int id) const { return nodes_[id]->requires_grad; }
  // The gradient buffer of node `id`, shaped like its value. *overwrite is true when nothing has
  // been accumulated yet (the caller may assign instead of add; the contents are undefined).
  Mat& GradFor(int id, bool* overwrite);
  // The gradient buffer of node `id`, zero-initialized on first use (for partial writes).
  Mat& ZeroedGrad(int id);
  // Adds `expr` into the gradient of node `id` (assigns on first touch).
  template <typename Expr>
  void AccumulateGrad(int id, const Expr& expr) {
    bool overwrite = false;
    Mat& g = GradFor(id, &overwrite);
    if (overwrite) {
      g = expr;
    } else {
      g += expr;
    }
  }

 private:
  void BackwardFrom(int out_id);

  std::vector<std::unique_ptr<Node<T>>> nodes_;
  int size_ = 0;
  bool grad_enabled_ = true;
  double gemm_flops_ = 0.0;
};

template <typename T>
const Matrix<T>& Var<T>::value() const {
  return tape_->value(id_);
}

template <typename T>
const Matrix<T>& Var<T>::grad() const {
  return tape_->ZeroedGrad(id_);
}

extern template class Tape<float>;
extern template class Tape<double>;

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_TAPE_H_
