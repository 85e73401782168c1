#include "core/learners/advantages.h"

#include <algorithm>
#include <cmath>

#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {

void ValueNorm::Update(absl::Span<const float> x) {
  CADP_CHECK(!x.empty()) << "ValueNorm::Update needs at least one value";
  double sum = 0, sum_sq = 0;
  for (float v : x) {
    sum += v;
    sum_sq += static_cast<double>(v) * v;
  }
  const double n = static_cast<double>(x.size());
  running_mean_ = beta_ * running_mean_ + (1 - beta_) * (sum / n);
  running_mean_sq_ = beta_ * running_mean_sq_ + (1 - beta_) * (sum_sq / n);
  debias_ = beta_ * debias_ + (1 - beta_);
}

double ValueNorm::mean() const { return running_mean_ / std::max(debias_, epsilon_); }

double ValueNorm::variance() const {
  const double m = mean();
  return std::max(running_mean_sq_ / std::max(debias_, epsilon_) - m * m, 1e-2);
}

double ValueNorm::Normalize(double x) const { return (x - mean()) / std::sqrt(variance()); }

double ValueNorm::Denormalize(double y) const { return y * std::sqrt(variance()) + mean(); }

void ValueNorm::Save(const std::string& prefix, nn::TensorArchive* archive) const {
  archive->PutDouble(prefix + ".mean", running_mean_);
  archive->PutDouble(prefix + ".mean_sq", running_mean_sq_);
  archive->PutDouble(prefix + ".debias", debias_);
}

absl::Status ValueNorm::Load(const std::string& prefix, const nn::TensorArchive& archive) {
  ASSIGN_OR_RETURN(double mean, archive.GetDouble(prefix + ".mean"));
  ASSIGN_OR_RETURN(double mean_sq, archive.GetDouble(prefix + ".mean_sq"));
  ASSIGN_OR_RETURN(double debias, archive.GetDouble(prefix + ".debias"));
  running_mean_ = mean, running_mean_sq_ = mean_sq, debias_ = debias;
  return absl::OkStatus();
}

namespace {

template <typename T>
void Gae(absl::Span<const T> rewards, absl::Span<const T> values, absl::Span<const T> next_masks,
         double gamma, double lambda, absl::Span<T> advantages, absl::Span<T> returns) {
  const size_t steps = rewards.size();
  CADP_CHECK(values.size() == steps + 1 && next_masks.size() == steps &&
             advantages.size() == steps && returns.size() == steps)
      << "ComputeGae: sizes T, T + 1, T, T, T";
  double next_advantage = 0;
  for (size_t k = steps; k-- > 0;) {
    const double m = next_masks[k];
    const double delta = rewards[k] + gamma * values[k + 1] * m - values[k];
    next_advantage = delta + gamma * lambda * m * next_advantage;
    advantages[k] = static_cast<T>(next_advantage);
    returns[k] = static_cast<T>(next_advantage + values[k]);
  }
}

template <typename T>
void Normalize(absl::Span<T> advantages, absl::Span<const float> active) {
  CADP_CHECK(advantages.size() == active.size()) << "NormalizeAdvantages: one flag per entry";
  double sum = 0, count = 0;
  for (size_t k = 0; k < advantages.size(); ++k) {
    if (active[k] == 1) sum += advantages[k], count += 1;
  }
  if (count == 0) return;
  const double mean = sum / count;
  double squares = 0;
  for (size_t k = 0; k < advantages.size(); ++k) {
    if (active[k] == 1) squares += (advantages[k] - mean) * (advantages[k] - mean);
  }
  const double std = std::sqrt(squares / count);
  for (T& a : advantages) a = static_cast<T>((a - mean) / (std + 1e-5));
}

}  // namespace

void ComputeGae(absl::Span<const float> rewards, absl::Span<const float> values,
                absl::Span<const float> next_masks, double gamma, double lambda,
                absl::Span<float> advantages, absl::Span<float> returns) {
  Gae(rewards, values, next_masks, gamma, lambda, advantages, returns);
}

void ComputeGae(absl::Span<const double> rewards, absl::Span<const double> values,
                absl::Span<const double> next_masks, double gamma, double lambda,
                absl::Span<double> advantages, absl::Span<double> returns) {
  Gae(rewards, values, next_masks, gamma, lambda, advantages, returns);
}

void NormalizeAdvantages(absl::Span<float> advantages, absl::Span<const float> active) {
  Normalize(advantages, active);
}

void NormalizeAdvantages(absl::Span<double> advantages, absl::Span<const float> active) {
  Normalize(advantages, active);
}

}  // namespace cadp
