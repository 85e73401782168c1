#include "core/nn/tape.h"

#include "core/util/logging.h"

namespace cadp::nn {

template <typename T>
void Tape<T>::Reset() {
  size_ = 0;
  gemm_flops_ = 0.0;
}

template <typename T>
Var<T> Tape<T>::NewNode(typename Node<T>::BackwardFn backward,
                        std::initializer_list<Var<T>> inputs) {
  if (size_ == static_cast<int>(nodes_.size())) nodes_.push_back(std::make_unique<Node<T>>());
  Node<T>& n = *nodes_[size_];
  n.backward = backward;
  n.in.clear();
  n.ext_value = nullptr;
  n.ext_grad = nullptr;
  n.idx.clear();
  n.grad_ready = false;
  bool rg = false;
  for (const Var<T>& v : inputs) {
    CADP_CHECK(v.tape() == this) << "a Var from another tape or from before Reset()";
    CADP_CHECK(v.id() < size_) << "a stale Var";
    n.in.push_back(v.id());
    rg = rg || nodes_[v.id()]->requires_grad;
  }
  n.requires_grad = rg && grad_enabled_ && backward != nullptr;
  return Var<T>(this, size_++);
}

template <typename T>
Var<T> Tape<T>::NewNode(typename Node<T>::BackwardFn backward, const std::vector<Var<T>>& inputs) {
  Var<T> v = NewNode(backward, {});
  Node<T>& n = node(v.id());
  bool rg = false;
  for (const Var<T>& in : inputs) {
    CADP_CHECK(in.tape() == this && in.id() < v.id()) << "a Var from another tape or pass";
    n.in.push_back(in.id());
    rg = rg || nodes_[in.id()]->requires_grad;
  }
  n.requires_grad = rg && grad_enabled_ && backward != nullptr;
  return v;
}

template <typename T>
Var<T> Tape<T>::InputRef(const Mat* value) {
  Var<T> v = NewNode(nullptr, {});
  node(v.id()).ext_value = value;
  return v;
}

template <typename T>
Var<T> Tape<T>::Param(Parameter<T>* p) {
  Var<T> v = NewNode(nullptr, {});
  Node<T>& n = node(v.id());
  n.ext_value = &p->value;
  if (grad_enabled_) {
    n.ext_grad = &p->grad;
    n.requires_grad = true;
    if (p->grad.rows() != p->value.rows() || p->grad.cols() != p->value.cols()) {
      p->grad.setZero(p->value.rows(), p->value.cols());
    }
  }
  return v;
}

template <typename T>
typename Tape<T>::Mat& Tape<T>::GradFor(int id, bool* overwrite) {
  Node<T>& n = *nodes_[id];
  if (n.ext_grad != nullptr) {
    *overwrite = false;
    return *n.ext_grad;
  }
  if (!n.grad_ready) {
    const Mat& v = n.val();
    n.grad.resize(v.rows(), v.cols());
    n.grad_ready = true;
    *overwrite = true;
  } else {
    *overwrite = false;
  }
  return n.grad;
}

template <typename T>
typename Tape<T>::Mat& Tape<T>::ZeroedGrad(int id) {
  bool overwrite = false;
  Mat& g = GradFor(id, &overwrite);
  if (overwrite) g.setZero();
  return g;
}

template <typename T>
void Tape<T>::Backward(Var<T> loss) {
  CADP_CHECK(loss.value().rows() == 1 && loss.value().cols() == 1)
      << "Backward(loss) needs a 1x1 loss; use Backward(out, seed)";
  Backward(loss, Mat::Constant(1, 1, T(1)));
}

template <typename T>
void Tape<T>::Backward(Var<T> out, const Mat& seed) {
  CADP_CHECK(out.tape() == this && out.id() < size_) << "a Var from another tape or pass";
  for (int k = 0; k < size_; ++k) nodes_[k]->grad_ready = false;
  Node<T>& o = *nodes_[out.id()];
  if (!o.requires_grad) return;
  CADP_CHECK(seed.rows() == o.val().rows() && seed.cols() == o.val().cols()) << "seed shape";
  AccumulateGrad(out.id(), seed);
  BackwardFrom(out.id());
}

template <typename T>
void Tape<T>::BackwardFrom(int out_id) {
  for (int k = out_id; k >= 0; --k) {
    Node<T>& n = *nodes_[k];
    if (!n.requires_grad || n.backward == nullptr || !n.grad_ready) continue;
    n.backward(*this, n);
  }
}

template class Tape<float>;
template class Tape<double>;

}  // namespace cadp::nn
