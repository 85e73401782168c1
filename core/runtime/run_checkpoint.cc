// Run: checkpoint I/O (what a checkpoint holds, writing, loading, restoring).
// Declared in core/runtime/run.h; helpers shared by the run*.cc files in run_internal.h.
#include "core/runtime/run.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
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
namespace fs = std::filesystem;
using run_internal::kCheckpointFormat;
using run_internal::kWindowTestPrefix;

std::vector<int64_t> Run::CheckpointSteps() const {
  std::vector<int64_t> steps;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(fs::path(run_dir_) / "checkpoints", ec)) {
    const std::string name = entry.path().filename().string();
    int64_t t;
    if (absl::EndsWith(name, ".ckpt") && absl::SimpleAtoi(absl::StripSuffix(name, ".ckpt"), &t)) {
      steps.push_back(t);
    }
  }
  std::sort(steps.begin(), steps.end());
  return steps;
}

absl::StatusOr<int64_t> Run::WriteCheckpoint() {
  nn::TensorArchive a;
  int64_t t_env;
  {
    absl::MutexLock lock(&mu_);
    t_env = status_.t_env;
    a.PutInt("format", kCheckpointFormat);
    a.PutInt("t_env", status_.t_env);
    a.PutInt("episode", status_.episode);
    a.PutInt("phase", status_.phase == Phase::kPruning ? 1 : 0);
    a.PutInt("phase_manual", status_.phase_manual ? 1 : 0);
  }
  // A finished run has released its collected data: its later checkpoints carry none.
  algorithm_->Save(config_.checkpoint.include_replay, &a);
  a.PutInt("last_test_t", last_test_t_);
  a.PutInt("last_log_t", last_log_t_);
  a.PutInt("tested_once", tested_once_ ? 1 : 0);
  a.PutInt("window.episodes", window_.episodes);
  a.PutInt("window.wins", window_.wins);
  a.PutInt("window.learner_steps", window_.learner_steps);
  a.PutInt("window.t_env_start", window_.t_env_start);
  a.PutDouble("window.return_sum", window_.return_sum);
  a.PutDouble("window.length_sum", window_.length_sum);
  const std::vector<LearnerMetric>& metrics = algorithm_->metrics();
  for (size_t k = 0; k < metrics.size(); ++k) {
    a.PutDouble(metrics[k].window_entry,
                k < window_.learner_sums.size() ? window_.learner_sums[k] : 0.0);
  }
  // An evaluation that ran since the last log point goes into the next record; without it a run
  // restored from a checkpoint written in between would log that record without its test fields.
  // Named "window.test.<NN>.<key>": the archive sorts its names, and the index keeps the
  // record's key order, so the restored run writes the very same line.
  const Json::Members& pending = window_.test.members();
  for (size_t i = 0; i < pending.size(); ++i) {
    a.PutDouble(absl::StrFormat("%s%02d.%s", kWindowTestPrefix, i, pending[i].first),
                pending[i].second.number());
  }
  a.PutRngState("rng.test", test_rng_.state());
  for (int i = 0; i < runner_->size(); ++i) {
    a.PutRngState(absl::StrCat("rng.env.", i), runner_->env(i).random_state());
  }
  for (int i = 0; i < test_runner_->size(); ++i) {
    a.PutRngState(absl::StrCat("rng.test_env.", i), test_runner_->env(i).random_state());
  }
  const fs::path dir = fs::path(run_dir_) / "checkpoints";
  const std::string path = (dir / absl::StrCat(t_env, ".ckpt")).string();
  RETURN_IF_ERROR(a.WriteFile(path));
  last_checkpoint_t_ = t_env;
  // Keep the newest `keep` checkpoints.
  std::vector<int64_t> steps = CheckpointSteps();
  for (size_t i = 0; i + config_.checkpoint.keep < steps.size(); ++i) {
    std::error_code ec;
    fs::remove(dir / absl::StrCat(steps[i], ".ckpt"), ec);
  }
  {
    absl::MutexLock lock(&mu_);
    status_.latest_checkpoint_t_env = t_env;
  }
  AddEvent(RunEvent::Kind::kCheckpoint, Json::Object({{"t_env", t_env}, {"path", path}}));
  WriteStatus();
  return t_env;
}

absl::Status Run::LoadCheckpoint(const std::string& path, bool load_replay) {
  ASSIGN_OR_RETURN(nn::TensorArchive a, nn::TensorArchive::ReadFile(path));
  ASSIGN_OR_RETURN(int64_t format, a.GetInt("format"));
  if (format != kCheckpointFormat) {
    return absl::DataLossError(
        absl::StrCat(path, ": checkpoint format ", format, ", expected ", kCheckpointFormat));
  }
  // load_replay false skips stored data (the algorithm refills it: design 6).
  RETURN_IF_ERROR(algorithm_->Load(a, load_replay));
  ASSIGN_OR_RETURN(int64_t t_env, a.GetInt("t_env"));
  ASSIGN_OR_RETURN(int64_t episode, a.GetInt("episode"));
  ASSIGN_OR_RETURN(int64_t phase, a.GetInt("phase"));
  ASSIGN_OR_RETURN(int64_t manual, a.GetInt("phase_manual"));
  ASSIGN_OR_RETURN(last_test_t_, a.GetInt("last_test_t"));
  ASSIGN_OR_RETURN(last_log_t_, a.GetInt("last_log_t"));
  ASSIGN_OR_RETURN(int64_t tested, a.GetInt("tested_once"));
  tested_once_ = tested != 0;
  window_ = Window();
  window_.start = absl::Now();
  ASSIGN_OR_RETURN(int64_t w_episodes, a.GetInt("window.episodes"));
  ASSIGN_OR_RETURN(int64_t w_wins, a.GetInt("window.wins"));
  ASSIGN_OR_RETURN(int64_t w_steps, a.GetInt("window.learner_steps"));
  window_.episodes = static_cast<int>(w_episodes);
  window_.wins = static_cast<int>(w_wins);
  window_.learner_steps = static_cast<int>(w_steps);
  ASSIGN_OR_RETURN(window_.t_env_start, a.GetInt("window.t_env_start"));
  ASSIGN_OR_RETURN(window_.return_sum, a.GetDouble("window.return_sum"));
  ASSIGN_OR_RETURN(window_.length_sum, a.GetDouble("window.length_sum"));
  const std::vector<LearnerMetric>& metrics = algorithm_->metrics();
  window_.learner_sums.assign(metrics.size(), 0.0);
  for (size_t k = 0; k < metrics.size(); ++k) {
    ASSIGN_OR_RETURN(window_.learner_sums[k], a.GetDouble(metrics[k].window_entry));
  }
  for (const auto& [name, entry] : a.entries()) {
    if (!absl::StartsWith(name, kWindowTestPrefix)) continue;
    if (!window_.test.is_object()) window_.test = Json::Object();
    ASSIGN_OR_RETURN(double value, a.GetDouble(name));
    const std::string indexed = name.substr(std::string(kWindowTestPrefix).size());
    window_.test.Set(indexed.substr(indexed.find('.') + 1), value);  // in index order
  }
  ASSIGN_OR_RETURN(auto test, a.GetRngState("rng.test"));
  test_rng_.set_state(test);
  for (int i = 0; i < runner_->size(); ++i) {
    ASSIGN_OR_RETURN(auto s, a.GetRngState(absl::StrCat("rng.env.", i)));
    runner_->env(i).set_random_state(s);
  }
  for (int i = 0; i < test_runner_->size(); ++i) {
    ASSIGN_OR_RETURN(auto s, a.GetRngState(absl::StrCat("rng.test_env.", i)));
    test_runner_->env(i).set_random_state(s);
  }
  last_checkpoint_t_ = t_env;
  {
    absl::MutexLock lock(&mu_);
    status_.t_env = t_env;
    status_.episode = episode;
    status_.phase = phase != 0 ? Phase::kPruning : Phase::kAdvising;
    status_.phase_manual = manual != 0;
    status_.latest_checkpoint_t_env = t_env;
  }
  PublishSnapshot();
  return absl::OkStatus();
}

absl::StatusOr<int64_t> Run::SaveCheckpoint() {
  {
    absl::MutexLock lock(&mu_);
    if (worker_active_) {
      checkpoint_requested_ = true;
      checkpoint_result_ = -1;
      auto done = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
        return !checkpoint_requested_ || !worker_active_;
      };
      mu_.AwaitWithTimeout(absl::Condition(&done), absl::Seconds(120));
      if (checkpoint_requested_ && worker_active_) {
        return absl::DeadlineExceededError("the run did not reach an iteration boundary in time");
      }
      if (!checkpoint_requested_ && (checkpoint_result_ >= 0 || !checkpoint_status_.ok())) {
        if (!checkpoint_status_.ok()) return checkpoint_status_;
        return checkpoint_result_;
      }
      // The worker ended first (a pause, stop or the end of training): write it here.
      checkpoint_requested_ = false;
    }
  }
  absl::MutexLock exclusive(&exclusive_);
  return WriteCheckpoint();
}

absl::Status Run::Restore(int64_t t_env) {
  // Held throughout: a concurrent Resume must not start a worker in the middle of the restore.
  absl::MutexLock lifecycle(&lifecycle_mu_);
  {
    absl::MutexLock lock(&mu_);
    if (status_.state == RunState::kRunning) {
      return absl::FailedPreconditionError("pause the run before restoring a checkpoint");
    }
  }
  if (worker_.joinable()) worker_.join();
  absl::MutexLock exclusive(&exclusive_);
  std::vector<int64_t> steps = CheckpointSteps();
  if (steps.empty())
    return absl::NotFoundError(absl::StrCat("run ", run_id_, " has no checkpoints"));
  if (t_env == 0) t_env = steps.back();
  if (std::find(steps.begin(), steps.end(), t_env) == steps.end()) {
    return absl::NotFoundError(
        absl::StrCat("run ", run_id_, " has no checkpoint at t_env ", t_env));
  }
  RETURN_IF_ERROR(
      LoadCheckpoint((fs::path(run_dir_) / "checkpoints" / absl::StrCat(t_env, ".ckpt")).string()));
  TruncateMetrics(t_env);
  {
    absl::MutexLock lock(&mu_);
    status_.state = RunState::kPaused;
    status_.error.clear();
  }
  WriteStatus();
  return absl::OkStatus();
}

}  // namespace cadp
