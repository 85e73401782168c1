// Parameter and Module: named, trainable tensors and the objects that own them.
//
// A Parameter holds a value and its gradient (same shape; the gradient accumulates across
// Tape::Backward calls until ZeroGrad). Its `shape` is the shape PyTorch gives the same tensor
// (a bias is stored as a [1, out] row but has torch shape {out}), which serialization and
// ExportPolicy-style exports use. A Module owns parameters and names them with PyTorch state_dict
// names ("fc1.weight", "rnn.weight_hh", "att.toqueries.weight", ...) through AppendParameters.
//
// Not thread-safe: a Module and its parameters belong to one learner thread; copy the values out
// (CopyParameterValues) to publish a snapshot.
//
// Example:
//   cadp::nn::Linear<float> fc1(72, 64, rng);
//   auto params = fc1.NamedParameters("fc1");  // {"fc1.weight" [64,72], "fc1.bias" [64]}
#ifndef CADP_CORE_NN_PARAMETER_H_
#define CADP_CORE_NN_PARAMETER_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "core/nn/tensor.h"

namespace cadp::nn {

template <typename T>
struct Parameter {
  Parameter() = default;
  // A [rows, cols] parameter of zeros whose PyTorch shape is `torch_shape` (rows*cols elements).
  Parameter(Index rows, Index cols, std::vector<int64_t> torch_shape)
      : shape(std::move(torch_shape)),
        value(Matrix<T>::Zero(rows, cols)),
        grad(Matrix<T>::Zero(rows, cols)) {}

  std::vector<int64_t> shape;
  Matrix<T> value;
  Matrix<T> grad;
};

template <typename T>
struct NamedParameter {
  std::string name;
  Parameter<T>* param;
};

template <typename T>
using ParameterList = std::vector<NamedParameter<T>>;

// Joins a prefix and a local name with '.', as PyTorch's state_dict does ("" + "w" = "w").
std::string JoinName(absl::string_view prefix, absl::string_view name);

template <typename T>
class Module {
 public:
  virtual ~Module() = default;
  // Appends this module's parameters, named JoinName(prefix, local name), to *out in a fixed
  // order (the order of PyTorch's state_dict for the equivalent module).
  virtual void AppendParameters(absl::string_view prefix, ParameterList<T>* out) = 0;

  ParameterList<T> NamedParameters(absl::string_view prefix = "") {
    ParameterList<T> out;
    AppendParameters(prefix, &out);
    return out;
  }
};

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_PARAMETER_H_
