// Run: evaluation (test episodes per execution mode) and the metrics log records.
// Declared in core/runtime/run.h; helpers shared by the run*.cc files in run_internal.h.
#include "core/runtime/run.h"

#include <algorithm>
#include <new>
#include <optional>
#include <sstream>

#include <unistd.h>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"
#include "core/envs/episode_batch.h"
#include "core/envs/registry.h"
#include "core/mixers/registry.h"
#include "core/nn/serialize.h"
#include "core/rollout/episode_runner.h"
#include "core/util/logging.h"
#include "core/util/parallel.h"
#include "core/runtime/run_internal.h"
#include "core/util/status_macros.h"

namespace cadp {
using run_internal::kEvaluateSeedOffset;
using run_internal::MakeEnvs;
using run_internal::ModeName;

absl::Status Run::EvaluateAndLog(bool evaluate, bool force_log) {
  int64_t t_env, episode;
  Phase phase;
  std::shared_ptr<const Policy> policy;
  {
    absl::MutexLock lock(&mu_);
    t_env = status_.t_env;
    episode = status_.episode;
    phase = status_.phase;
    policy = snapshot_;
  }
  if (evaluate && config_.evaluation.test_episodes > 0) {
    last_test_t_ = t_env;
    Json test = Json::Object();
    std::vector<std::pair<ExecutionMode, const char*>> modes;
    if (IsCadp(config_)) {
      // CADP(D) first, then CADP(C), as the authors' run.py ("student", then "teacher").
      modes = {{ExecutionMode::kDecentralized, "test_d_"},
               {ExecutionMode::kCentralized, "test_c_"}};
    } else {
      modes = {{ExecutionMode::kDecentralized, "test_"}};
    }
    for (const auto& [mode, prefix] : modes) {
      int done = 0, wins = 0;
      double returns = 0, lengths = 0;
      while (done < config_.evaluation.test_episodes) {
        {
          // A long evaluation must not hold up StopRun (nothing continues a stopped run; a pause
          // waits, so that the continuation stays exact).
          absl::MutexLock lock(&mu_);
          if (stop_requested_) return absl::CancelledError("the run is stopping");
        }
        ASSIGN_OR_RETURN(auto eps, test_runner_->Run(*policy, mode, 0.0, test_rng_, nullptr));
        for (const EpisodeSummary& e : eps) {
          if (done == config_.evaluation.test_episodes) break;
          ++done;
          wins += e.battle_won ? 1 : 0;
          returns += e.episode_return;
          lengths += e.length;
        }
      }
      const double won = static_cast<double>(wins) / done;
      test.Set(absl::StrCat(prefix, "return_mean"), returns / done);
      test.Set(absl::StrCat(prefix, "battle_won_mean"), won);
      test.Set(absl::StrCat(prefix, "ep_length_mean"), lengths / done);
      AddEvent(RunEvent::Kind::kEvaluation,
               Json::Object({{"mode", ModeName(mode)},
                             {"episodes", done},
                             {"battle_won_mean", won},
                             {"return_mean", returns / done},
                             {"episode_length_mean", lengths / done}}));
    }
    window_.test = test;
    tested_once_ = true;
  }
  if (!force_log && t_env - last_log_t_ < config_.log_interval_t_env) return absl::OkStatus();
  if (force_log && t_env == last_log_t_) return absl::OkStatus();  // nothing new
  last_log_t_ = t_env;
  const double seconds = std::max(1e-9, absl::ToDoubleSeconds(absl::Now() - window_.start));
  Json record = Json::Object({{"t_env", t_env},
                              {"episode", episode},
                              {"phase", phase == Phase::kPruning ? "pruning" : "advising"}});
  for (const auto& [key, value] : algorithm_->CollectionFields(t_env)) record.Set(key, value);
  if (window_.episodes > 0) {
    record.Set("train_return_mean", window_.return_sum / window_.episodes);
    record.Set("train_battle_won_mean", static_cast<double>(window_.wins) / window_.episodes);
    record.Set("train_ep_length_mean", window_.length_sum / window_.episodes);
  }
  if (window_.learner_steps > 0) {
    const double n = window_.learner_steps;
    const std::vector<LearnerMetric>& metrics = algorithm_->metrics();
    for (size_t k = 0; k < metrics.size() && k < window_.learner_sums.size(); ++k) {
      record.Set(metrics[k].key, window_.learner_sums[k] / n);
    }
  }
  record.Set("env_steps_per_s", (t_env - window_.t_env_start) / seconds);
  record.Set("learner_steps_per_s", window_.learner_steps / seconds);
  for (const auto& [key, value] : window_.test.members()) record.Set(key, value);
  window_ = Window();
  window_.t_env_start = t_env;
  window_.start = absl::Now();
  {
    absl::MutexLock lock(&mu_);
    metrics_.push_back(record);
    status_.latest_metrics = record;
  }
  // A record the disk refused stays in memory (GetMetrics has it) and reaches the file with the
  // next write that succeeds; the error pauses the run (Work).
  const absl::Status written = WriteMetricsRecord(&record);
  AddEvent(RunEvent::Kind::kProgress, record);
  WriteStatus();
  return written;
}

absl::StatusOr<std::vector<EvaluationResult>> Run::Evaluate(std::vector<ExecutionMode> modes,
                                                            int episodes, bool record) const {
  if (episodes < 0) return absl::InvalidArgumentError("episodes must not be negative");
  if (episodes == 0) episodes = config_.evaluation.test_episodes;
  if (modes.empty()) {
    modes = IsCadp(config_) ? std::vector<ExecutionMode>{ExecutionMode::kCentralized,
                                                         ExecutionMode::kDecentralized}
                            : std::vector<ExecutionMode>{ExecutionMode::kDecentralized};
  }
  for (ExecutionMode m : modes) {
    if (m == ExecutionMode::kCentralized && !IsCadp(config_)) {
      return absl::FailedPreconditionError(
          "centralized execution needs a CADP agent; this run's agent has only the "
          "decentralized forward");
    }
  }
  std::shared_ptr<const Policy> policy = this->policy();
  std::vector<EvaluationResult> out;
  for (ExecutionMode mode : modes) {
    ASSIGN_OR_RETURN(auto envs, MakeEnvs(config_, 1, config_.seed + kEvaluateSeedOffset));
    EpisodeRunner runner(std::move(envs));
    Rng rng = Rng(config_.seed).Fork(4);
    EvaluationResult r;
    r.mode = mode;
    for (int e = 0; e < episodes; ++e) {
      std::vector<EpisodeTrace> traces(1);
      ASSIGN_OR_RETURN(auto eps,
                       runner.Run(*policy, mode, 0.0, rng, nullptr, record ? &traces : nullptr));
      r.battle_won_mean += eps[0].battle_won ? 1 : 0;
      r.return_mean += eps[0].episode_return;
      r.episode_length_mean += eps[0].length;
      if (record) r.traces.push_back(std::move(traces[0]));
    }
    r.episodes = episodes;
    if (episodes > 0) {
      r.battle_won_mean /= episodes;
      r.return_mean /= episodes;
      r.episode_length_mean /= episodes;
    }
    out.push_back(std::move(r));
  }
  return out;
}

}  // namespace cadp
