// Run: creation, opening, the worker loop (collect, train, target updates, the phase
// schedule) and the memory estimate.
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
#include "core/util/file_io.h"
#include "core/util/logging.h"
#include "core/util/parallel.h"
#include "core/runtime/run_internal.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace fs = std::filesystem;
using run_internal::kEventLog;
using run_internal::kTestSeedOffset;
using run_internal::MakeEnvs;
using run_internal::NowRfc3339;
using run_internal::ParseRunState;
using run_internal::ReadText;
using run_internal::WriteText;

int64_t RunMemory::total() const { return replay_bytes + batch_bytes + parameter_bytes; }

AlgorithmSetup MakeAlgorithmSetup(const RunConfig& c, const EnvironmentSpec& spec) {
  return AlgorithmSetup{.agent = c.agent, .mixer = c.mixer, .learner = c.learner,
                        .exploration = c.exploration, .pruning = c.pruning, .spec = spec,
                        .seed = c.seed, .parallel_envs = c.runner.parallel_envs};
}

RunMemory EstimateRunMemory(const RunConfig& c, const EnvironmentSpec& spec) {
  RunMemory m;
  // Validation has rejected an unknown algorithm before any estimate is asked for.
  const AlgorithmType* type = FindAlgorithmType(c.learner.name);
  if (type == nullptr || !type->estimate_memory) return m;
  const AlgorithmMemory a = type->estimate_memory(MakeAlgorithmSetup(c, spec));
  m.replay_bytes = a.data_bytes;
  m.batch_bytes = a.batch_bytes;
  m.parameter_bytes = a.parameter_bytes;
  return m;
}

int64_t DefaultRunMemoryLimit() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page <= 0) return 0;
  return static_cast<int64_t>(pages) * page / 4 * 3;
}

const char* RunStateName(RunState state) {
  switch (state) {
    case RunState::kCreated:
      return "RUN_STATE_CREATED";
    case RunState::kRunning:
      return "RUN_STATE_RUNNING";
    case RunState::kPaused:
      return "RUN_STATE_PAUSED";
    case RunState::kCompleted:
      return "RUN_STATE_COMPLETED";
    case RunState::kStopped:
      return "RUN_STATE_STOPPED";
    case RunState::kFailed:
      return "RUN_STATE_FAILED";
  }
  return "RUN_STATE_UNSPECIFIED";
}

const char* PhaseName(Phase phase) {
  return phase == Phase::kPruning ? "PHASE_PRUNING" : "PHASE_ADVISING";
}

Run::Run(std::string run_id, RunConfig config, std::string run_dir, std::string preset)
    : run_id_(std::move(run_id)),
      config_(std::move(config)),
      run_dir_(std::move(run_dir)),
      preset_(std::move(preset)) {}

Run::~Run() {
  {
    absl::MutexLock lock(&mu_);
    if (worker_active_) pause_requested_ = true;
  }
  absl::MutexLock lifecycle(&lifecycle_mu_);
  if (worker_.joinable()) worker_.join();
}

absl::StatusOr<std::unique_ptr<Run>> Run::Create(std::string run_id, RunConfig config,
                                                 std::string run_dir, std::string preset,
                                                 int64_t max_memory_bytes) {
  RETURN_IF_ERROR(ValidateRunConfig(config));
  // Resolved once and stored in config.json: the count, not the machine, fixes the results.
  if (config.learner.threads == 0) {
    config.learner.threads = std::min(LearnerThreadCap(), config.learner.batch_size);
  }
  std::error_code ec;
  if (fs::exists(fs::path(run_dir) / "config.json")) {
    return absl::AlreadyExistsError(absl::StrCat("a run already lives in ", run_dir));
  }
  fs::create_directories(fs::path(run_dir) / "checkpoints", ec);
  if (ec) return absl::InternalError(absl::StrCat("cannot create ", run_dir, ": ", ec.message()));
  std::unique_ptr<Run> run(
      new Run(std::move(run_id), std::move(config), std::move(run_dir), std::move(preset)));
  if (absl::Status st = run->Init(max_memory_bytes); !st.ok()) {
    fs::remove_all(run->run_dir_, ec);  // nothing of a run that never was
    return st;
  }
  {
    absl::MutexLock lock(&run->mu_);
    run->status_.created_at = NowRfc3339();
  }
  const fs::path dir(run->run_dir_);
  absl::Status written =
      WriteText(dir / "config.json", RunConfigToJson(run->config_).Dump(2) + "\n");
  if (written.ok()) written = WriteText(dir / "metrics.jsonl", "");
  if (written.ok()) written = WriteText(dir / kEventLog, "");
  if (!written.ok()) {
    fs::remove_all(dir, ec);  // a full disk: nothing of a run that never was
    return written;
  }
  run->WriteStatus();
  return run;
}

absl::Status Run::Init(int64_t max_memory_bytes) {
  const int k = config_.runner.parallel_envs;
  ASSIGN_OR_RETURN(auto envs, MakeEnvs(config_, k, config_.seed));
  spec_ = envs[0]->spec();
  if (max_memory_bytes > 0) {
    const RunMemory m = EstimateRunMemory(config_, spec_);
    if (m.total() > max_memory_bytes) {
      constexpr double kMiB = 1 << 20;
      return absl::ResourceExhaustedError(absl::StrFormat(
          "the run would need about %.0f MiB (replay buffer %.0f, learner batch %.0f, parameters "
          "%.0f), over the limit of %.0f MiB; lower learner.buffer_size, learner.batch_size, the "
          "network sizes or env_options.episode_limit",
          m.total() / kMiB, m.replay_bytes / kMiB, m.batch_bytes / kMiB, m.parameter_bytes / kMiB,
          max_memory_bytes / kMiB));
    }
  }
  const int k_test = std::max(1, std::min(k, config_.evaluation.test_episodes));
  ASSIGN_OR_RETURN(auto test_envs, MakeEnvs(config_, k_test, config_.seed + kTestSeedOffset));
  runner_ = std::make_unique<EpisodeRunner>(std::move(envs));
  test_runner_ = std::make_unique<EpisodeRunner>(std::move(test_envs));
  // The algorithm holds its collected data (the replay buffer, the bulk of a run's memory) only
  // while the run can train (PrepareTraining); a finished run, or one opened from disk in a final
  // state, holds none. It forks its own streams of the seed (1 and 2 for the Q-learner).
  ASSIGN_OR_RETURN(algorithm_, CreateAlgorithm(MakeAlgorithmSetup(config_, spec_)));
  test_rng_ = Rng(config_.seed).Fork(3);
  // PyMARL tests right after the first training episode.
  last_test_t_ = -config_.evaluation.test_interval - 1;
  window_ = Window();
  window_.start = absl::Now();
  absl::MutexLock lock(&mu_);
  status_.run_id = run_id_;
  status_.preset = preset_;
  snapshot_ = algorithm_->Snapshot();
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Run>> Run::Open(std::string run_id, std::string run_dir) {
  // What a kill in the middle of a write left (the server opens its runs before it serves, so
  // nothing writes here now).
  const int stale = RemoveStaleTemporaryFiles(run_dir) +
                    RemoveStaleTemporaryFiles((fs::path(run_dir) / "checkpoints").string());
  if (stale > 0) {
    CADP_LOG(INFO) << "run " << run_id << ": removed " << stale
                   << " temporary file(s) of writes a crash cut short";
  }
  ASSIGN_OR_RETURN(std::string config_text, ReadText(fs::path(run_dir) / "config.json"));
  ASSIGN_OR_RETURN(Json config_json, Json::Parse(config_text));
  RunConfig config;
  RETURN_IF_ERROR(ApplyRunConfigJson(&config, config_json));
  // Runs stored before learner.threads existed ran their learner on one thread.
  if (config.learner.threads == 0) config.learner.threads = 1;
  Json status_json = Json::Object();
  if (auto text = ReadText(fs::path(run_dir) / "status.json"); text.ok()) {
    ASSIGN_OR_RETURN(status_json, Json::Parse(*text));
  }
  std::unique_ptr<Run> run(
      new Run(std::move(run_id), config, std::move(run_dir), status_json["preset"].string()));
  RETURN_IF_ERROR(run->Init(/*max_memory_bytes=*/0));  // it was admitted when created
  RunState state = RunState::kCreated;
  if (!status_json["state"].is_null()) {
    ASSIGN_OR_RETURN(state, ParseRunState(status_json["state"].string()));
  }
  const std::vector<int64_t> steps = run->CheckpointSteps();
  // The newest checkpoint that loads: a damaged file (the rename makes a torn one impossible,
  // but disks fail) costs the steps since the one before, not the run.
  absl::Status loaded = absl::OkStatus();
  for (auto step = steps.rbegin(); step != steps.rend(); ++step) {
    // A finished run needs no replay buffer to evaluate, act or export (RestoreRun loads one).
    const bool final_state = state == RunState::kCompleted || state == RunState::kStopped ||
                             state == RunState::kFailed;
    const std::string path =
        (fs::path(run->run_dir_) / "checkpoints" / absl::StrCat(*step, ".ckpt")).string();
    loaded = run->LoadCheckpoint(path, /*load_replay=*/!final_state);
    if (loaded.ok()) break;
    CADP_LOG(WARNING) << "run " << run->run_id_ << ": " << path << " does not load (" << loaded
                      << "); trying the checkpoint before it";
  }
  RETURN_IF_ERROR(loaded);
  // A run that was running when the server went away continues from its latest checkpoint.
  if (state == RunState::kRunning) state = steps.empty() ? RunState::kCreated : RunState::kPaused;
  int64_t t_env = 0;
  {
    absl::MutexLock lock(&run->mu_);
    run->status_.state = state;
    run->status_.created_at = status_json["created_at"].string();
    run->status_.error = status_json["error"].string();
    t_env = run->status_.t_env;
  }
  run->TruncateMetrics(t_env);
  run->LoadEvents();
  run->WriteStatus();
  return run;
}

absl::Status Run::Start() {
  absl::MutexLock lifecycle(&lifecycle_mu_);
  {
    absl::MutexLock lock(&mu_);
    if (status_.state != RunState::kCreated) {
      return absl::FailedPreconditionError(
          absl::StrCat("run ", run_id_, " is ", RunStateName(status_.state),
                       "; only a RUN_STATE_CREATED run can start (paused runs resume)"));
    }
    status_.state = RunState::kRunning;
    worker_active_ = true;
    worker_ = std::thread([this] { Work(); });
  }
  WriteStatus();  // a server that dies now finds the run RUNNING and brings it back paused
  return absl::OkStatus();
}

absl::Status Run::Resume() {
  absl::MutexLock lifecycle(&lifecycle_mu_);
  {
    absl::MutexLock lock(&mu_);
    if (status_.state != RunState::kPaused) {
      return absl::FailedPreconditionError(absl::StrCat(
          "run ", run_id_, " is ", RunStateName(status_.state), "; only a paused run resumes"));
    }
    // The previous worker has exited (it set PAUSED last); join it before starting another.
  }
  if (worker_.joinable()) worker_.join();
  {
    absl::MutexLock lock(&mu_);
    if (status_.state != RunState::kPaused) {
      return absl::FailedPreconditionError("the run changed state meanwhile");
    }
    status_.state = RunState::kRunning;
    status_.error.clear();  // why it paused, if it paused by itself
    waiting_for_host_.clear();
    worker_active_ = true;
    worker_ = std::thread([this] { Work(); });
  }
  WriteStatus();
  return absl::OkStatus();
}

std::string Run::waiting_for_host() const {
  absl::MutexLock lock(&mu_);
  return status_.state == RunState::kPaused ? waiting_for_host_ : std::string();
}

absl::Status Run::Pause() {
  absl::MutexLock lock(&mu_);
  if (status_.state != RunState::kRunning) {
    return absl::FailedPreconditionError(
        absl::StrCat("run ", run_id_, " is ", RunStateName(status_.state), ", not running"));
  }
  pause_requested_ = true;
  // The worker finishes its iteration (an evaluation may take a few seconds) and checkpoints.
  auto idle = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return !worker_active_; };
  mu_.AwaitWithTimeout(absl::Condition(&idle), absl::Seconds(120));
  return absl::OkStatus();
}

absl::Status Run::Stop() {
  {
    absl::MutexLock lock(&mu_);
    switch (status_.state) {
      case RunState::kRunning: {
        stop_requested_ = true;
        auto idle = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return !worker_active_; };
        mu_.AwaitWithTimeout(absl::Condition(&idle), absl::Seconds(120));
        return absl::OkStatus();
      }
      case RunState::kCreated:
      case RunState::kPaused:
        break;
      default:
        return absl::FailedPreconditionError(absl::StrCat("run ", run_id_, " has already ended (",
                                                          RunStateName(status_.state), ")"));
    }
  }
  Finish(RunState::kStopped, "");
  absl::MutexLock exclusive(&exclusive_);
  algorithm_->ReleaseTraining();
  return absl::OkStatus();
}

absl::Status Run::SetPhase(Phase phase) {
  if (!IsCadp(config_)) {
    return absl::FailedPreconditionError(
        "phases exist only for CADP agents (agent.kind AGENT_KIND_CADP)");
  }
  {
    absl::MutexLock lock(&mu_);
    status_.phase = phase;
    status_.phase_manual = true;
  }
  AddEvent(RunEvent::Kind::kPhaseChange,
           Json::Object({{"phase", PhaseName(phase)}, {"manual", true}}));
  WriteStatus();
  return absl::OkStatus();
}

bool Run::Wait(absl::Duration timeout) {
  absl::MutexLock lock(&mu_);
  auto idle = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return !worker_active_; };
  return mu_.AwaitWithTimeout(absl::Condition(&idle), timeout);
}

void Run::Work() {
  SetCurrentThreadName("cadp-run");
  absl::MutexLock exclusive(&exclusive_);
  RunState final_state = RunState::kRunning;
  std::string error;
  while (true) {
    bool pause = false, stop = false, checkpoint = false;
    int64_t t_env;
    {
      absl::MutexLock lock(&mu_);
      pause = pause_requested_;
      stop = stop_requested_;
      checkpoint = checkpoint_requested_;
      t_env = status_.t_env;
    }
    if (checkpoint) {
      auto written = WriteCheckpoint();
      absl::MutexLock lock(&mu_);
      checkpoint_requested_ = false;
      checkpoint_status_ = written.status();
      checkpoint_result_ = written.ok() ? *written : -1;
    }
    if (stop || pause || t_env > config_.t_max) {
      if (!stop && !pause) {
        // The end of training: log what happened since the last record.
        if (absl::Status st = EvaluateAndLog(false, /*force_log=*/true); !st.ok()) {
          CADP_LOG(ERROR) << "run " << run_id_ << ": final log failed: " << st;
        }
      }
      if (auto written = WriteCheckpoint(); !written.ok()) {
        CADP_LOG(ERROR) << "run " << run_id_ << ": checkpoint failed: " << written.status();
        error = absl::StrCat("the last checkpoint failed: ", written.status().message());
      }
      final_state = stop ? RunState::kStopped : (pause ? RunState::kPaused : RunState::kCompleted);
      break;
    }
    absl::Status st;
    try {
      st = Iterate();
    } catch (const std::bad_alloc&) {
      // The admission estimate is not exact (and other runs share the machine): fail this run,
      // keep the server and its checkpoints.
      st = absl::ResourceExhaustedError("out of memory during training");
    }
    if (absl::IsCancelled(st)) continue;  // a stop cut the iteration short: stop at the top
    if (IsStorageError(st)) {
      // The disk refused a checkpoint or a record (full, most likely): the run's state is whole
      // in memory, so it pauses rather than fails, and ResumeRun continues once there is room.
      // No pause checkpoint: it would meet the same disk. A stop asked for meanwhile still stops.
      {
        absl::MutexLock lock(&mu_);
        final_state = stop_requested_ ? RunState::kStopped : RunState::kPaused;
      }
      error = absl::StrFormat(
          "paused by a failed write at t_env %d: %s; make room, then ResumeRun (the newest "
          "checkpoint on disk is t_env %d)",
          status().t_env, st.message(), last_checkpoint_t_);
      CADP_LOG(ERROR) << "run " << run_id_ << ": " << error;
      break;
    }
    if (IsEnvironmentFault(st)) {
      // A hosted environment's host left or misbehaved: the iteration's episodes are dropped
      // (nothing of them was stored) and the run waits, whole, for a host to come back.
      {
        absl::MutexLock lock(&mu_);
        final_state = stop_requested_ ? RunState::kStopped : RunState::kPaused;
        if (final_state == RunState::kPaused) waiting_for_host_ = config_.scenario;
      }
      error = absl::StrFormat("paused at t_env %d by an environment fault: %s", status().t_env,
                              st.message());
      CADP_LOG(ERROR) << "run " << run_id_ << ": " << error;
      break;
    }
    if (!st.ok()) {
      final_state = RunState::kFailed;
      error = std::string(st.message());
      CADP_LOG(ERROR) << "run " << run_id_ << " failed: " << st;
      break;
    }
  }
  {
    absl::MutexLock lock(&mu_);
    pause_requested_ = stop_requested_ = false;
  }
  if (final_state == RunState::kPaused) {
    {
      absl::MutexLock lock(&mu_);
      status_.state = RunState::kPaused;
      status_.error = error;
    }
    WriteStatus();  // before PauseRun returns (it waits for the worker), as Finish does
    absl::MutexLock lock(&mu_);
    worker_active_ = false;
  } else {
    algorithm_->ReleaseTraining();  // the final checkpoint is written; acting needs the weights
    Finish(final_state, error);
    absl::MutexLock lock(&mu_);
    worker_active_ = false;
  }
}

absl::Status Run::Iterate() {
  RETURN_IF_ERROR(algorithm_->PrepareTraining());
  const bool cadp = IsCadp(config_);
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
  IterationContext context;
  context.t_env = t_env;
  context.episode = episode;
  context.pruning_weight = cadp && phase == Phase::kPruning ? config_.pruning.alpha : 0.0;
  // The behaviour policy is the centralized network for CADP agents (cadp-reference 3.4).
  context.behaviour = cadp ? ExecutionMode::kCentralized : ExecutionMode::kDecentralized;
  context.policy = policy.get();
  ASSIGN_OR_RETURN(IterationResult result, algorithm_->Iterate(*runner_, context));
  const std::vector<EpisodeSummary>& episodes = result.episodes;
  if (result.env_steps >= 0) t_env += result.env_steps;
  for (size_t i = 0; i < episodes.size(); ++i) {
    if (result.env_steps < 0) t_env += episodes[i].length;
    ++episode;
    ++window_.episodes;
    window_.wins += episodes[i].battle_won ? 1 : 0;
    window_.return_sum += episodes[i].episode_return;
    window_.length_sum += episodes[i].length;
  }
  {
    absl::MutexLock lock(&mu_);
    status_.t_env = t_env;
    status_.episode = episode;
  }
  if (result.learner_steps > 0) {
    window_.learner_steps += result.learner_steps;
    window_.learner_sums.resize(result.metric_sums.size(), 0.0);
    for (size_t k = 0; k < result.metric_sums.size(); ++k) {
      window_.learner_sums[k] += result.metric_sums[k];
    }
    PublishSnapshot();
  }
  // The schedule: PRUNING once t_env passes T, unless the phase was set by hand.
  bool switched = false;
  {
    absl::MutexLock lock(&mu_);
    if (cadp && !status_.phase_manual && status_.phase == Phase::kAdvising &&
        t_env > config_.pruning.start_t_env) {
      status_.phase = Phase::kPruning;
      switched = true;
    }
  }
  if (switched) {
    AddEvent(RunEvent::Kind::kPhaseChange,
             Json::Object({{"phase", PhaseName(Phase::kPruning)}, {"manual", false}}));
  }
  const bool evaluate = t_env - last_test_t_ >= config_.evaluation.test_interval;
  RETURN_IF_ERROR(EvaluateAndLog(evaluate, /*force_log=*/false));
  if (config_.checkpoint.interval_t_env > 0 &&
      t_env - last_checkpoint_t_ >= config_.checkpoint.interval_t_env) {
    RETURN_IF_ERROR(WriteCheckpoint().status());
  }
  return absl::OkStatus();
}

void Run::PublishSnapshot() {
  std::shared_ptr<const Policy> fresh = algorithm_->Snapshot();
  absl::MutexLock lock(&mu_);
  snapshot_ = std::move(fresh);
  status_.train_steps = algorithm_->train_steps();
}

std::shared_ptr<const Policy> Run::policy() const {
  absl::MutexLock lock(&mu_);
  return snapshot_;
}

void Run::Finish(RunState state, const std::string& error) {
  {
    absl::MutexLock lock(&mu_);
    status_.state = state;
    status_.error = error;
  }
  if (state == RunState::kFailed) {
    AddEvent(RunEvent::Kind::kFailed, Json::Object({{"error", error}}));
  } else {
    AddEvent(RunEvent::Kind::kFinished, Json::Object({{"state", RunStateName(state)}}));
  }
  WriteStatus();
}

}  // namespace cadp
