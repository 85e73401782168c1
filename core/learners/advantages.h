// The pieces of on-policy actor-critic training that are pure arithmetic (issue 13's rMAPPO; the
// facts are ../shared/reference/baselines-vd-pg.md sections 1.5 and 1.6):
//
//   ValueNorm - marlbenchmark/on-policy's running normaliser of value targets (its default, not
//               PopArt): running means of x and x^2 with a debias term, beta = 0.99999,
//               epsilon 1e-5, variance clamped to at least 1e-2 (sigma >= 0.1). The critic
//               outputs normalised values; Update runs on every minibatch's returns before they
//               are normalised.
//   ComputeGae - generalised advantage estimation over one (episode, agent) sequence:
//                  delta_t = r_t + gamma * v_{t+1} * m_{t+1} - v_t
//                  A_t     = delta_t + gamma * lambda * m_{t+1} * A_{t+1}
//                  R_t     = A_t + v_t
//                with values already de-normalised (raw reward units), m_{t+1} = 0 when the
//                episode ended at step t (no bootstrap through a terminal step).
//   NormalizeAdvantages - (A - mean) / (std + 1e-5) over the active entries only (population
//                std), applied to every entry, as on-policy's PPO trainer does once per train().
//
// Statistics are kept in double (the reference keeps float32 tensors; double only makes the
// running sums exact to more digits). Not thread-safe; a learner owns its ValueNorm.
//
// Example:
//   ValueNorm norm;
//   norm.Update(returns);                     // one minibatch's raw returns
//   float target = norm.Normalize(returns[0]);
//   ComputeGae(rewards, values, next_masks, 0.99, 0.95, &advantages, &returns);
#ifndef CADP_CORE_LEARNERS_ADVANTAGES_H_
#define CADP_CORE_LEARNERS_ADVANTAGES_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "core/nn/serialize.h"

namespace cadp {

class ValueNorm {
 public:
  explicit ValueNorm(double beta = 0.99999, double epsilon = 1e-5)
      : beta_(beta), epsilon_(epsilon) {}

  // One minibatch of raw targets (at least one value).
  void Update(absl::Span<const float> x);
  // The debiased running mean and variance (variance >= 1e-2); 0 and 1e-2 before any update.
  double mean() const;
  double variance() const;
  double Normalize(double x) const;
  double Denormalize(double y) const;

  // The running statistics under "<prefix>.mean", ".mean_sq", ".debias".
  void Save(const std::string& prefix, nn::TensorArchive* archive) const;
  absl::Status Load(const std::string& prefix, const nn::TensorArchive& archive);

 private:
  double beta_, epsilon_;
  double running_mean_ = 0, running_mean_sq_ = 0, debias_ = 0;
};

// rewards [T], values [T + 1] (v_T: the value after the last step, ignored when m_T is 0) and
// next_masks [T] (m_{t+1}: 1 if the episode continues after step t, else 0), all in raw reward
// units; writes advantages [T] and returns [T]. gamma, lambda in [0, 1].
void ComputeGae(absl::Span<const float> rewards, absl::Span<const float> values,
                absl::Span<const float> next_masks, double gamma, double lambda,
                absl::Span<float> advantages, absl::Span<float> returns);
// The same in double (the learner's double instantiation, for the PyTorch oracle).
void ComputeGae(absl::Span<const double> rewards, absl::Span<const double> values,
                absl::Span<const double> next_masks, double gamma, double lambda,
                absl::Span<double> advantages, absl::Span<double> returns);

// In place over all entries, with mean and population std over those whose active flag is 1;
// entries are left as they are when none is active.
void NormalizeAdvantages(absl::Span<float> advantages, absl::Span<const float> active);
void NormalizeAdvantages(absl::Span<double> advantages, absl::Span<const float> active);

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_ADVANTAGES_H_
