// Optimizers with PyTorch semantics (Adam, RMSprop), global gradient-norm clipping, and the
// parameter-list utilities a learner needs (zeroing gradients, copying into a target network).
//
// An optimizer holds pointers to the parameters it updates (they must outlive it) and its own
// state (moments, step count), which SaveState/LoadState move through a TensorArchive under
// names derived from the parameter names. Not thread-safe: one learner thread.
//
// Example (one learner step, as PyMARL does it):
//   auto params = agent.NamedParameters();          // plus the mixer's
//   cadp::nn::Adam<float> adam(params, {.lr = 5e-4});
//   cadp::nn::ZeroGrad(params);
//   tape.Backward(loss);
//   const double grad_norm = cadp::nn::ClipGradNorm(params, 10.0);
//   adam.Step();
//   cadp::nn::CopyParameterValues(params, target_params);  // every 200 episodes
#ifndef CADP_CORE_NN_OPTIM_H_
#define CADP_CORE_NN_OPTIM_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "core/nn/parameter.h"
#include "core/nn/serialize.h"

namespace cadp::nn {

// Sets every parameter's gradient to zero (keeping its storage).
template <typename T>
void ZeroGrad(const ParameterList<T>& params);

// The L2 norm of all gradients together.
template <typename T>
double GlobalGradNorm(const ParameterList<T>& params);

// torch.nn.utils.clip_grad_norm_: scales every gradient by max_norm / (norm + 1e-6) when that is
// below 1. Returns the norm before clipping.
template <typename T>
double ClipGradNorm(const ParameterList<T>& params, double max_norm);

// Copies values (not gradients) parameter by parameter: the lists must have the same names and
// shapes in the same order (INVALID_ARGUMENT otherwise, and nothing is copied).
template <typename T>
absl::Status CopyParameterValues(const ParameterList<T>& from, const ParameterList<T>& to);

template <typename T>
class Optimizer {
 public:
  explicit Optimizer(ParameterList<T> params) : params_(std::move(params)) {}
  virtual ~Optimizer() = default;
  Optimizer(const Optimizer&) = delete;
  Optimizer& operator=(const Optimizer&) = delete;

  // One update from the current gradients.
  virtual void Step() = 0;
  // Stores the state under prefix + "." + ...; LoadState restores it (NOT_FOUND or
  // INVALID_ARGUMENT if the archive does not hold state for these parameters; nothing changes).
  virtual void SaveState(absl::string_view prefix, TensorArchive* archive) const = 0;
  virtual absl::Status LoadState(const TensorArchive& archive, absl::string_view prefix) = 0;

  void ZeroGrad() { nn::ZeroGrad(params_); }
  const ParameterList<T>& params() const { return params_; }
  int64_t step_count() const { return step_; }
  double lr() const { return lr_; }
  void set_lr(double lr) { lr_ = lr; }

 protected:
  ParameterList<T> params_;
  int64_t step_ = 0;
  double lr_ = 0;
};

struct AdamOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 0.0;
};

// torch.optim.Adam (amsgrad off): m = b1 m + (1-b1) g, v = b2 v + (1-b2) g^2,
// p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps); weight decay adds wd * p to g.
template <typename T>
class Adam : public Optimizer<T> {
 public:
  Adam(ParameterList<T> params, AdamOptions options);
  void Step() override;
  void SaveState(absl::string_view prefix, TensorArchive* archive) const override;
  absl::Status LoadState(const TensorArchive& archive, absl::string_view prefix) override;

 private:
  AdamOptions options_;
  std::vector<Matrix<T>> exp_avg_;
  std::vector<Matrix<T>> exp_avg_sq_;
};

struct RmsPropOptions {
  double lr = 1e-2;
  double alpha = 0.99;
  double eps = 1e-8;
  double weight_decay = 0.0;
};

// torch.optim.RMSprop (no momentum, not centered): v = a v + (1-a) g^2, p -= lr g / (sqrt(v) +
// eps).
template <typename T>
class RmsProp : public Optimizer<T> {
 public:
  RmsProp(ParameterList<T> params, RmsPropOptions options);
  void Step() override;
  void SaveState(absl::string_view prefix, TensorArchive* archive) const override;
  absl::Status LoadState(const TensorArchive& archive, absl::string_view prefix) override;

 private:
  RmsPropOptions options_;
  std::vector<Matrix<T>> square_avg_;
};

extern template class Adam<float>;
extern template class Adam<double>;
extern template class RmsProp<float>;
extern template class RmsProp<double>;

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_OPTIM_H_
