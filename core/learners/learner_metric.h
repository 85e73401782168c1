// LearnerMetric: one scalar a learner step reports, as the Run logs it. A learner (or an
// algorithm, core/algorithms/algorithm.h) declares its list, so the Run writes whatever keys an
// algorithm has: this list is the metrics schema's one table.
#ifndef CADP_CORE_LEARNERS_LEARNER_METRIC_H_
#define CADP_CORE_LEARNERS_LEARNER_METRIC_H_

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

namespace cadp {

struct LearnerMetric {
  std::string key;           // the metrics.jsonl key, the mean over a log window's steps: "td_loss"
  std::string window_entry;  // the checkpoint entry of the window's running sum: "window.td_loss"
};

// The metrics of `keys`, each with the window entry "window.<key>".
template <size_t K>
std::vector<LearnerMetric> MetricsOf(const char* const (&keys)[K]) {
  std::vector<LearnerMetric> out;
  for (const char* key : keys) out.push_back({key, std::string("window.") + key});
  return out;
}

// One step's values by key, values[k] for keys[k].
template <size_t K>
std::vector<std::pair<std::string, double>> NamedValues(const char* const (&keys)[K],
                                                        const double (&values)[K]) {
  std::vector<std::pair<std::string, double>> out;
  for (size_t k = 0; k < K; ++k) out.push_back({keys[k], values[k]});
  return out;
}

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_LEARNER_METRIC_H_
