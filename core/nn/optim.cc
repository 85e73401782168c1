#include "core/nn/optim.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace cadp::nn {

template <typename T>
void ZeroGrad(const ParameterList<T>& params) {
  for (const NamedParameter<T>& p : params) {
    p.param->grad.setZero(p.param->value.rows(), p.param->value.cols());
  }
}

template <typename T>
double GlobalGradNorm(const ParameterList<T>& params) {
  double sum = 0;
  for (const NamedParameter<T>& p : params) {
    sum += p.param->grad.template cast<double>().squaredNorm();
  }
  return std::sqrt(sum);
}

template <typename T>
double ClipGradNorm(const ParameterList<T>& params, double max_norm) {
  const double norm = GlobalGradNorm(params);
  const double coef = max_norm / (norm + 1e-6);
  if (coef < 1.0) {
    for (const NamedParameter<T>& p : params) p.param->grad *= static_cast<T>(coef);
  }
  return norm;
}

template <typename T>
absl::Status CopyParameterValues(const ParameterList<T>& from, const ParameterList<T>& to) {
  if (from.size() != to.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("copying ", from.size(), " parameters into ", to.size()));
  }
  for (size_t k = 0; k < from.size(); ++k) {
    if (from[k].name != to[k].name || from[k].param->shape != to[k].param->shape) {
      return absl::InvalidArgumentError(
          absl::StrCat("parameter ", k, ": ", from[k].name, " does not match ", to[k].name));
    }
  }
  for (size_t k = 0; k < from.size(); ++k) to[k].param->value = from[k].param->value;
  return absl::OkStatus();
}

// Loads one state tensor per parameter into *out (all or nothing).
template <typename T>
absl::Status LoadPerParameter(const TensorArchive& archive, absl::string_view prefix,
                              absl::string_view what, const ParameterList<T>& params,
                              std::vector<Matrix<T>>* out) {
  std::vector<Matrix<T>> loaded(params.size());
  for (size_t k = 0; k < params.size(); ++k) {
    const Parameter<T>& p = *params[k].param;
    RETURN_IF_ERROR(archive.GetMatrix(JoinName(JoinName(prefix, what), params[k].name), p.shape,
                                      p.value.rows(), p.value.cols(), &loaded[k]));
  }
  *out = std::move(loaded);
  return absl::OkStatus();
}

template <typename T>
void SavePerParameter(absl::string_view prefix, absl::string_view what,
                      const ParameterList<T>& params, const std::vector<Matrix<T>>& state,
                      TensorArchive* archive) {
  for (size_t k = 0; k < params.size(); ++k) {
    archive->PutMatrix(JoinName(JoinName(prefix, what), params[k].name), params[k].param->shape,
                       state[k]);
  }
}

// ---- Adam ----

template <typename T>
Adam<T>::Adam(ParameterList<T> params, AdamOptions options)
    : Optimizer<T>(std::move(params)), options_(options) {
  this->lr_ = options.lr;
  for (const NamedParameter<T>& p : this->params_) {
    exp_avg_.push_back(Matrix<T>::Zero(p.param->value.rows(), p.param->value.cols()));
    exp_avg_sq_.push_back(Matrix<T>::Zero(p.param->value.rows(), p.param->value.cols()));
  }
}

template <typename T>
void Adam<T>::Step() {
  ++this->step_;
  const double t = static_cast<double>(this->step_);
  const T b1 = static_cast<T>(options_.beta1), b2 = static_cast<T>(options_.beta2);
  const double bias_correction1 = 1.0 - std::pow(options_.beta1, t);
  const T bias_correction2_sqrt = static_cast<T>(std::sqrt(1.0 - std::pow(options_.beta2, t)));
  const T step_size = static_cast<T>(this->lr_ / bias_correction1);
  const T eps = static_cast<T>(options_.eps);
  const T wd = static_cast<T>(options_.weight_decay);
  for (size_t k = 0; k < this->params_.size(); ++k) {
    Parameter<T>& p = *this->params_[k].param;
    auto g = p.grad.array();
    auto m = exp_avg_[k].array();
    auto v = exp_avg_sq_[k].array();
    if (wd != T(0)) {
      m = m * b1 + (g + wd * p.value.array()) * (T(1) - b1);
      v = v * b2 + (g + wd * p.value.array()).square() * (T(1) - b2);
    } else {
      m = m * b1 + g * (T(1) - b1);
      v = v * b2 + g.square() * (T(1) - b2);
    }
    p.value.array() -= step_size * m / (v.sqrt() / bias_correction2_sqrt + eps);
  }
}

template <typename T>
void Adam<T>::SaveState(absl::string_view prefix, TensorArchive* archive) const {
  archive->PutInt(JoinName(prefix, "step"), this->step_);
  SavePerParameter(prefix, "exp_avg", this->params_, exp_avg_, archive);
  SavePerParameter(prefix, "exp_avg_sq", this->params_, exp_avg_sq_, archive);
}

template <typename T>
absl::Status Adam<T>::LoadState(const TensorArchive& archive, absl::string_view prefix) {
  ASSIGN_OR_RETURN(const int64_t step, archive.GetInt(JoinName(prefix, "step")));
  std::vector<Matrix<T>> m, v;
  RETURN_IF_ERROR(LoadPerParameter(archive, prefix, "exp_avg", this->params_, &m));
  RETURN_IF_ERROR(LoadPerParameter(archive, prefix, "exp_avg_sq", this->params_, &v));
  this->step_ = step;
  exp_avg_ = std::move(m);
  exp_avg_sq_ = std::move(v);
  return absl::OkStatus();
}

// ---- RMSprop ----

template <typename T>
RmsProp<T>::RmsProp(ParameterList<T> params, RmsPropOptions options)
    : Optimizer<T>(std::move(params)), options_(options) {
  this->lr_ = options.lr;
  for (const NamedParameter<T>& p : this->params_) {
    square_avg_.push_back(Matrix<T>::Zero(p.param->value.rows(), p.param->value.cols()));
  }
}

template <typename T>
void RmsProp<T>::Step() {
  ++this->step_;
  const T alpha = static_cast<T>(options_.alpha);
  const T lr = static_cast<T>(this->lr_);
  const T eps = static_cast<T>(options_.eps);
  const T wd = static_cast<T>(options_.weight_decay);
  for (size_t k = 0; k < this->params_.size(); ++k) {
    Parameter<T>& p = *this->params_[k].param;
    auto v = square_avg_[k].array();
    if (wd != T(0)) {
      v = v * alpha + (p.grad.array() + wd * p.value.array()).square() * (T(1) - alpha);
      p.value.array() -= lr * (p.grad.array() + wd * p.value.array()) / (v.sqrt() + eps);
    } else {
      v = v * alpha + p.grad.array().square() * (T(1) - alpha);
      p.value.array() -= lr * p.grad.array() / (v.sqrt() + eps);
    }
  }
}

template <typename T>
void RmsProp<T>::SaveState(absl::string_view prefix, TensorArchive* archive) const {
  archive->PutInt(JoinName(prefix, "step"), this->step_);
  SavePerParameter(prefix, "square_avg", this->params_, square_avg_, archive);
}

template <typename T>
absl::Status RmsProp<T>::LoadState(const TensorArchive& archive, absl::string_view prefix) {
  ASSIGN_OR_RETURN(const int64_t step, archive.GetInt(JoinName(prefix, "step")));
  std::vector<Matrix<T>> v;
  RETURN_IF_ERROR(LoadPerParameter(archive, prefix, "square_avg", this->params_, &v));
  this->step_ = step;
  square_avg_ = std::move(v);
  return absl::OkStatus();
}

template void ZeroGrad(const ParameterList<float>&);
template void ZeroGrad(const ParameterList<double>&);
template double GlobalGradNorm(const ParameterList<float>&);
template double GlobalGradNorm(const ParameterList<double>&);
template double ClipGradNorm(const ParameterList<float>&, double);
template double ClipGradNorm(const ParameterList<double>&, double);
template absl::Status CopyParameterValues(const ParameterList<float>&, const ParameterList<float>&);
template absl::Status CopyParameterValues(const ParameterList<double>&,
                                          const ParameterList<double>&);
template class Adam<float>;
template class Adam<double>;
template class RmsProp<float>;
template class RmsProp<double>;

}  // namespace cadp::nn
