// LearnerMetric: one scalar a learner step reports, as the Run logs it. A learner (or an
// algorithm, core/algorithms/algorithm.h) declares its list, so the Run writes whatever keys an
// algorithm has: this list is the metrics schema's one table.
#ifndef CADP_CORE_LEARNERS_LEARNER_METRIC_H_
#define CADP_CORE_LEARNERS_LEARNER_METRIC_H_

#include <string>

namespace cadp {

struct LearnerMetric {
  std::string key;           // the metrics.jsonl key, the mean over a log window's steps: "td_loss"
  std::string window_entry;  // the checkpoint entry of the window's running sum: "window.td_loss"
};

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_LEARNER_METRIC_H_
