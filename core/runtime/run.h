// Run: one training job (design section 2): config + environments + learner + replay buffer +
// runner + evaluator + metrics + checkpoints, executed by its own worker thread.
//
// States: CREATED -> RUNNING <-> PAUSED -> COMPLETED (t_max reached) | STOPPED | FAILED.
// Phases (CADP): ADVISING until t_env passes pruning.start_t_env, then PRUNING, unless SetPhase
// chose a phase by hand (the schedule then leaves it alone).
//
// The worker loop follows PyMARL's run.py: one iteration of the run's algorithm (learner.name,
// core/algorithms/algorithm.h: it collects episodes with its own strategy and trains; the
// Q-learner plays one episode per environment with the centralized epsilon-greedy behaviour
// policy, stores it in its replay buffer, takes one learner step once the buffer holds a batch and
// updates its target networks), then the CADP phase schedule, an evaluation of CADP(C) and CADP(D)
// every test_interval steps (one block for non-CADP agents), and a metrics record every
// log_interval_t_env steps appended to <run_dir>/metrics.jsonl (names: docs/algorithms.md,
// "Metrics"; the algorithm's own scalars are the keys its metrics() declares).
//
// Files in run_dir: config.json (the effective RunConfig), status.json (state, phase, counters;
// rewritten on every change), metrics.jsonl, checkpoints/<t_env>.ckpt (the run's counters, log
// window and RNG states of evaluation and environments, plus the algorithm's state: parameters,
// optimizer, target networks, its RNG streams, and with checkpoint.include_replay its collected
// data; written to a temporary file, fsynced, renamed).
//
// Crashes and full disks (core/util/file_io.h): every file is replaced whole through a rename or
// appended whole, so a kill at any moment leaves each one old or new (at most a torn last line of
// a .jsonl log, which Open drops); Open removes the temporary files a kill left and resumes from
// the newest checkpoint that loads. A write the disk refuses while training (a checkpoint, a
// metrics record) pauses the run, with status().error saying what failed; nothing in memory is
// lost, the checkpoints on disk stay as they were, and Resume continues once there is room.
// An environment fault (a client-hosted scenario's host left or misbehaved,
// core/envs/remote/remote_env.h) pauses the run the same way, with the fault in status().error;
// the episodes it cut are dropped, and waiting_for_host() names the scenario until Resume, which
// whoever hears of the host's return calls (the server's RunManager does).
//
// Thread-safety: all public methods are safe for concurrent use. The algorithm is touched only by
// the worker thread, or by the caller while no worker runs. Acting reads the
// immutable snapshot policy(), replaced after every learner step.
//
// Example:
//   ASSIGN_OR_RETURN(auto run, Run::Create("run-1", config, "var/cadp/runs/run-1", "qmix_cadp"));
//   RETURN_IF_ERROR(run->Start());
//   run->Wait();  // until COMPLETED, STOPPED or FAILED
#ifndef CADP_CORE_RUNTIME_RUN_H_
#define CADP_CORE_RUNTIME_RUN_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/agents/policy.h"
#include "core/envs/environment.h"
#include "core/algorithms/algorithm.h"
#include "core/rollout/episode_runner.h"
#include "core/runtime/run_config.h"
#include "core/util/json.h"

namespace cadp {

enum class RunState { kCreated, kRunning, kPaused, kCompleted, kStopped, kFailed };
enum class Phase { kAdvising, kPruning };

const char* RunStateName(RunState state);  // "RUN_STATE_RUNNING", ...
const char* PhaseName(Phase phase);        // "PHASE_ADVISING", ...

struct RunStatus {
  std::string run_id;
  std::string preset;
  RunState state = RunState::kCreated;
  Phase phase = Phase::kAdvising;
  bool phase_manual = false;
  int64_t t_env = 0;
  int64_t episode = 0;
  std::string created_at;  // RFC 3339
  std::string error;       // why it FAILED, or why it PAUSED by itself (a write the disk refused)
  int64_t latest_checkpoint_t_env = 0;
  int64_t train_steps = 0;  // learner steps behind the current weights
  Json latest_metrics;      // the newest metrics record (null before the first)
};

// One entry of the run's event log (WatchRun streams these).
struct RunEvent {
  enum class Kind { kProgress, kEvaluation, kPhaseChange, kCheckpoint, kFinished, kFailed };
  int64_t sequence = 0;
  int64_t t_env = 0;
  Kind kind = Kind::kProgress;
  Json data;  // progress: the metrics record; evaluation: {mode, episodes, battle_won_mean,
              // return_mean, episode_length_mean}; phase: {phase, manual}; checkpoint:
              // {t_env, path}; finished: {state}; failed: {error}
};

// The memory a run will hold, estimated from its config and spec before anything is allocated
// (the algorithm's estimate: for the Q-learner the replay buffer exactly, the learner's batch tape
// and the parameters by their dominant terms), so that a config asking for more than the machine
// has is refused instead of killing the server.
struct RunMemory {
  int64_t replay_bytes = 0;
  int64_t batch_bytes = 0;
  int64_t parameter_bytes = 0;
  int64_t total() const;
};
RunMemory EstimateRunMemory(const RunConfig& config, const EnvironmentSpec& spec);

// Three quarters of this machine's physical memory (0 if unknown): Run::Create's default limit.
// It leaves room for the server and the system, not for a second run of that size.
int64_t DefaultRunMemoryLimit();

// Result of greedy test episodes in one mode.
struct EvaluationResult {
  ExecutionMode mode = ExecutionMode::kDecentralized;
  int episodes = 0;
  double battle_won_mean = 0;
  double return_mean = 0;
  double episode_length_mean = 0;
  std::vector<EpisodeTrace> traces;  // with record
};

class Run {
 public:
  // A new run in `run_dir` (created; must not hold a run yet). INVALID_ARGUMENT for a bad
  // config, NOT_FOUND for an unknown scenario.
  // RESOURCE_EXHAUSTED when EstimateRunMemory exceeds max_memory_bytes (0: no limit).
  static absl::StatusOr<std::unique_ptr<Run>> Create(
      std::string run_id, RunConfig config, std::string run_dir, std::string preset,
      int64_t max_memory_bytes = DefaultRunMemoryLimit());
  // The run stored in `run_dir` (config.json, status.json, the latest checkpoint). A run that was
  // RUNNING comes back PAUSED at its latest checkpoint.
  static absl::StatusOr<std::unique_ptr<Run>> Open(std::string run_id, std::string run_dir);

  ~Run();  // stops the worker (as PauseRun would) and joins it
  Run(const Run&) = delete;
  Run& operator=(const Run&) = delete;

  // CREATED -> RUNNING (FAILED_PRECONDITION otherwise).
  absl::Status Start();
  // RUNNING -> PAUSED: the worker finishes its iteration, writes a checkpoint and exits.
  absl::Status Pause();
  // PAUSED -> RUNNING.
  absl::Status Resume();
  // The scenario whose environment fault paused the run, empty unless it is paused so.
  std::string waiting_for_host() const;
  // Any live state -> STOPPED (final checkpoint written when the run has a network).
  absl::Status Stop();
  // Manual phase from now on (FAILED_PRECONDITION for non-CADP agents).
  absl::Status SetPhase(Phase phase);
  // Blocks until no worker runs (the run is not RUNNING) or `timeout` passes; true if idle.
  bool Wait(absl::Duration timeout = absl::InfiniteDuration());

  // Writes a checkpoint now (from the worker at its next iteration boundary when running).
  absl::StatusOr<int64_t> SaveCheckpoint();
  // Loads checkpoint `t_env` (0 = latest) into a run that is not RUNNING; the state becomes
  // PAUSED so Resume continues it. NOT_FOUND, DATA_LOSS (corrupt file).
  absl::Status Restore(int64_t t_env);

  // Greedy test episodes with the current snapshot, on fresh environments (does not disturb
  // training). `modes` empty = both for CADP agents, decentralized otherwise.
  absl::StatusOr<std::vector<EvaluationResult>> Evaluate(std::vector<ExecutionMode> modes,
                                                         int episodes, bool record) const;

  RunStatus status() const;
  const RunConfig& config() const { return config_; }
  const EnvironmentSpec& spec() const { return spec_; }
  const std::string& run_dir() const { return run_dir_; }
  // The latest immutable acting snapshot (never null after Create).
  std::shared_ptr<const Policy> policy() const;
  // Metrics records with t_env >= since (all kept in memory and in metrics.jsonl); with `limit`
  // > 0 only the newest `limit` of them (copied alone, however long the log).
  std::vector<Json> Metrics(int64_t since_t_env = 0, size_t limit = 0) const;
  // Events with sequence >= from, at most `limit` of them (the oldest); waits up to `timeout` for
  // one if none yet. The log is kept in events.jsonl and survives restarts (a run reopened at its
  // checkpoint logs again from there, so t_env can step back). `finished` is set when the run has
  // reached a final state and no later events will come. A bounded `limit` keeps a reader that
  // replays a long history (WatchRun from the start) from copying all of it at once.
  std::vector<RunEvent> Events(int64_t from, absl::Duration timeout, bool* finished,
                               size_t limit = SIZE_MAX) const;
  // The sequence number the next event will get (WatchRun "from now").
  int64_t NextEventSequence() const;

 private:
  Run(std::string run_id, RunConfig config, std::string run_dir, std::string preset);
  // Builds environments, learner and buffers; RESOURCE_EXHAUSTED past max_memory_bytes (0: any).
  absl::Status Init(int64_t max_memory_bytes);
  void Work();
  absl::Status Iterate();
  // Evaluates when asked, and appends a metrics record every log interval (or now, with
  // force_log).
  absl::Status EvaluateAndLog(bool evaluate, bool force_log);
  absl::StatusOr<int64_t> WriteCheckpoint();
  // load_replay false skips a stored replay buffer (the run then holds none).
  absl::Status LoadCheckpoint(const std::string& path, bool load_replay = true);
  void PublishSnapshot();
  // Appends to the event log, in memory and in events.jsonl.
  void AddEvent(RunEvent::Kind kind, Json data);
  // Appends the newest event to events.jsonl, or rewrites the file from events_ when an earlier
  // write failed.
  absl::Status WriteEventLog() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Appends `record` to metrics.jsonl (nullptr: none), or rewrites the file from metrics_ (which
  // holds `record` already) when an earlier write failed. A storage error (core/util/file_io.h)
  // leaves the file to be rewritten by the next call.
  absl::Status WriteMetricsRecord(const Json* record);
  // Reads events.jsonl back (Open).
  void LoadEvents();
  void WriteStatus();
  void Finish(RunState state, const std::string& error);
  // Drops metrics records after t_env, in memory and in metrics.jsonl (rewritten only when it
  // holds more or a torn line; if the disk refuses, before the next record).
  void TruncateMetrics(int64_t t_env);
  std::vector<int64_t> CheckpointSteps() const;

  const std::string run_id_;
  const RunConfig config_;
  const std::string run_dir_;
  const std::string preset_;
  EnvironmentSpec spec_;

  // Owned by the worker (or by a caller while no worker runs).
  std::unique_ptr<Algorithm> algorithm_;
  std::unique_ptr<EpisodeRunner> runner_;
  std::unique_ptr<EpisodeRunner> test_runner_;
  Rng test_rng_;
  int64_t last_test_t_ = 0;
  int64_t last_log_t_ = 0;
  int64_t last_checkpoint_t_ = 0;
  bool tested_once_ = false;
  bool metrics_file_stale_ = false;  // metrics.jsonl lags metrics_ (a write failed)
  // Since the last log point.
  struct Window {
    int episodes = 0, wins = 0, learner_steps = 0;
    double return_sum = 0, length_sum = 0;
    // The learner's scalars summed over its steps, in the order of algorithm_->metrics().
    std::vector<double> learner_sums;
    int64_t t_env_start = 0;
    absl::Time start;
    Json test;  // the evaluation fields, when one ran in this window
  } window_;

  mutable absl::Mutex mu_;
  mutable absl::CondVar changed_;
  RunStatus status_ ABSL_GUARDED_BY(mu_);
  std::shared_ptr<const Policy> snapshot_ ABSL_GUARDED_BY(mu_);
  std::vector<Json> metrics_ ABSL_GUARDED_BY(mu_);
  std::vector<RunEvent> events_ ABSL_GUARDED_BY(mu_);
  bool events_file_stale_ ABSL_GUARDED_BY(mu_) = false;  // events.jsonl lags events_
  bool pause_requested_ ABSL_GUARDED_BY(mu_) = false;
  bool stop_requested_ ABSL_GUARDED_BY(mu_) = false;
  std::string waiting_for_host_ ABSL_GUARDED_BY(mu_);
  bool checkpoint_requested_ ABSL_GUARDED_BY(mu_) = false;
  int64_t checkpoint_result_ ABSL_GUARDED_BY(mu_) = -1;
  absl::Status checkpoint_status_ ABSL_GUARDED_BY(mu_);
  bool worker_active_ ABSL_GUARDED_BY(mu_) = false;
  absl::Mutex status_file_mu_;  // serializes WriteStatus
  // Serializes what starts or joins the worker thread (Start, Resume, Restore, the destructor):
  // joining one std::thread from two callers is undefined (it hung the server under fuzzing).
  absl::Mutex lifecycle_mu_;
  absl::Mutex exclusive_;  // held by the worker for its whole life, and by idle-time operations
  std::thread worker_ ABSL_GUARDED_BY(lifecycle_mu_);
};

}  // namespace cadp

#endif  // CADP_CORE_RUNTIME_RUN_H_
