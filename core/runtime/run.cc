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
#include "core/learners/q_learner.h"
#include "core/mixers/registry.h"
#include "core/nn/serialize.h"
#include "core/runtime/episode_runner.h"
#include "core/runtime/epsilon_schedule.h"
#include "core/runtime/replay_buffer.h"
#include "core/util/logging.h"
#include "core/util/parallel.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace fs = std::filesystem;
namespace {

constexpr int64_t kCheckpointFormat = 1;
// Checkpoint entries of the evaluation fields not yet logged (absent in older checkpoints, which
// then restore without them, as before).
constexpr char kWindowTestPrefix[] = "window.test.";
// Seeds of the evaluation environments, apart from the training environments' seed + i.
constexpr uint64_t kTestSeedOffset = 100000;
constexpr uint64_t kEvaluateSeedOffset = 200000;

constexpr const char* kEventLog = "events.jsonl";

const char* EventKindName(RunEvent::Kind kind) {
  switch (kind) {
    case RunEvent::Kind::kProgress: return "progress";
    case RunEvent::Kind::kEvaluation: return "evaluation";
    case RunEvent::Kind::kPhaseChange: return "phase_change";
    case RunEvent::Kind::kCheckpoint: return "checkpoint";
    case RunEvent::Kind::kFinished: return "finished";
    case RunEvent::Kind::kFailed: return "failed";
  }
  return "progress";
}

// One line of events.jsonl.
std::string EventLine(const RunEvent& e) {
  return Json::Object({{"sequence", e.sequence},
                       {"t_env", e.t_env},
                       {"kind", EventKindName(e.kind)},
                       {"data", e.data}})
             .Dump() +
         "\n";
}

std::optional<RunEvent::Kind> ParseEventKind(const std::string& name) {
  for (RunEvent::Kind k : {RunEvent::Kind::kProgress, RunEvent::Kind::kEvaluation,
                           RunEvent::Kind::kPhaseChange, RunEvent::Kind::kCheckpoint,
                           RunEvent::Kind::kFinished, RunEvent::Kind::kFailed}) {
    if (name == EventKindName(k)) return k;
  }
  return std::nullopt;
}

}  // namespace

int64_t RunMemory::total() const { return replay_bytes + batch_bytes + parameter_bytes; }

RunMemory EstimateRunMemory(const RunConfig& c, const EnvironmentSpec& spec) {
  RunMemory m;
  m.replay_bytes = ReplayBuffer::Bytes(c.learner.buffer_size, spec);
  // The learner's tape over a sampled batch, for the online and the target networks: per (episode,
  // step, agent) row the GRU (about 12 hidden-sized values with its gates), the advice (per head
  // q, k, v and the scores) and the inputs; per (episode, step) the mixer's hypernetwork outputs.
  const double rows = static_cast<double>(c.learner.batch_size) * (spec.episode_limit + 1);
  const double h = c.agent.hidden_dim, e = c.agent.attention_embed_dim,
               heads = c.agent.attention_heads, n = spec.n_agents;
  const double per_agent = 12 * h + heads * (3 * e + n) + 2 * (spec.obs_size + spec.n_actions + n);
  // The mixer's own estimates (core/mixers/registry.h); a config that does not resolve has been
  // rejected by validation before any estimate is asked for, and counts no mixer here.
  const MixerType* mixer = FindMixerType(c.mixer.name);
  const auto mixer_params = ResolveMixerParams(c.mixer);
  const auto mixer_estimate = [&](const auto& fn) {
    return mixer != nullptr && mixer_params.ok() && fn ? fn(*mixer_params, spec) : 0.0;
  };
  const double per_step = mixer != nullptr ? mixer_estimate(mixer->activations_per_row) : 0.0;
  m.batch_bytes = static_cast<int64_t>(2 * rows * (n * per_agent + per_step) * sizeof(float));
  // Weights, gradients, two Adam moments, the target copy and the acting snapshot: six copies.
  const double in = spec.obs_size + spec.n_actions + n;
  const double agent_params = in * h + 3 * 2 * h * h + h * (spec.n_actions + 1) +
                              heads * 3 * h * e + heads * e * h;
  const double mixer_count = mixer != nullptr ? mixer_estimate(mixer->parameter_count) : 0.0;
  m.parameter_bytes = static_cast<int64_t>(6 * (agent_params + mixer_count) * sizeof(float));
  return m;
}

int64_t DefaultRunMemoryLimit() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page <= 0) return 0;
  return static_cast<int64_t>(pages) * page / 4 * 3;
}

namespace {

absl::Status WriteText(const fs::path& path, const std::string& text) {
  // One writer per file at a time (WriteStatus serializes status.json's; the others are written
  // by whoever holds the run exclusively), so one temporary name per file suffices.
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    if (!out) return absl::InternalError(absl::StrCat("cannot write ", tmp.string()));
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec)
    return absl::InternalError(absl::StrCat("cannot rename ", tmp.string(), ": ", ec.message()));
  return absl::OkStatus();
}

absl::StatusOr<std::string> ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path.string()));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

absl::StatusOr<RunState> ParseRunState(const std::string& name) {
  for (RunState s : {RunState::kCreated, RunState::kRunning, RunState::kPaused,
                     RunState::kCompleted, RunState::kStopped, RunState::kFailed}) {
    if (name == RunStateName(s)) return s;
  }
  return absl::DataLossError(absl::StrCat("unknown run state '", name, "' in status.json"));
}

void PutRng(nn::TensorArchive* a, const std::string& name, const Rng::State& s) {
  for (int i = 0; i < 4; ++i) a->PutInt(absl::StrCat(name, ".", i), static_cast<int64_t>(s[i]));
}

absl::StatusOr<Rng::State> GetRng(const nn::TensorArchive& a, const std::string& name) {
  Rng::State s;
  for (int i = 0; i < 4; ++i) {
    ASSIGN_OR_RETURN(int64_t v, a.GetInt(absl::StrCat(name, ".", i)));
    s[i] = static_cast<uint64_t>(v);
  }
  return s;
}

std::string NowRfc3339() {
  return absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", absl::Now(), absl::UTCTimeZone());
}

absl::StatusOr<std::vector<std::unique_ptr<Environment>>> MakeEnvs(const RunConfig& c, int count,
                                                                   uint64_t seed) {
  std::vector<std::unique_ptr<Environment>> envs;
  for (int i = 0; i < count; ++i) {
    ASSIGN_OR_RETURN(auto env, MakeEnvironment(c.scenario, EnvironmentOptions(c.env_options),
                                               seed + static_cast<uint64_t>(i)));
    envs.push_back(std::move(env));
  }
  return envs;
}

const char* ModeName(ExecutionMode m) {
  return m == ExecutionMode::kCentralized ? "EXECUTION_MODE_CENTRALIZED"
                                          : "EXECUTION_MODE_DECENTRALIZED";
}

}  // namespace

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
  RETURN_IF_ERROR(WriteText(fs::path(run->run_dir_) / "config.json",
                            RunConfigToJson(run->config_).Dump(2) + "\n"));
  std::ofstream(fs::path(run->run_dir_) / "metrics.jsonl", std::ios::trunc);
  std::ofstream(fs::path(run->run_dir_) / kEventLog, std::ios::trunc);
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
  ASSIGN_OR_RETURN(learner_, QLearner::Create(config_.agent, config_.mixer, config_.learner,
                                              config_.pruning, spec_, config_.seed));
  // The replay buffer, the bulk of a run's memory, exists only while the run can train
  // (EnsureBuffer); a finished run, or one opened from disk in a final state, holds none.
  buffer_.reset();
  records_.clear();
  for (int i = 0; i < k; ++i) records_.push_back(ReplayBuffer::NewEpisode(spec_));
  batch_ = std::make_unique<EpisodeBatch>();
  const Rng root(config_.seed);
  sample_rng_ = root.Fork(1);
  explore_rng_ = root.Fork(2);
  test_rng_ = root.Fork(3);
  // PyMARL tests right after the first training episode.
  last_test_t_ = -config_.evaluation.test_interval - 1;
  window_ = Window();
  window_.start = absl::Now();
  absl::MutexLock lock(&mu_);
  status_.run_id = run_id_;
  status_.preset = preset_;
  snapshot_ = learner_->Snapshot();
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Run>> Run::Open(std::string run_id, std::string run_dir) {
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
  if (!steps.empty()) {
    // A finished run needs no replay buffer to evaluate, act or export (RestoreRun loads one).
    const bool final_state = state == RunState::kCompleted || state == RunState::kStopped ||
                             state == RunState::kFailed;
    RETURN_IF_ERROR(run->LoadCheckpoint(
        (fs::path(run->run_dir_) / "checkpoints" / absl::StrCat(steps.back(), ".ckpt")).string(),
        /*load_replay=*/!final_state));
  }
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
  RETURN_IF_ERROR(run->TruncateMetrics(t_env));
  run->LoadEvents();
  run->WriteStatus();
  return run;
}

absl::Status Run::TruncateMetrics(int64_t t_env) {
  // Records logged after the checkpoint are logged again when the run continues.
  std::vector<Json> kept;
  if (auto text = ReadText(fs::path(run_dir_) / "metrics.jsonl"); text.ok()) {
    std::istringstream lines(*text);
    std::string line;
    while (std::getline(lines, line)) {
      auto record = Json::Parse(line);
      if (record.ok() && (*record)["t_env"].number() <= t_env) kept.push_back(*std::move(record));
    }
  }
  std::string rewritten;
  for (const Json& r : kept) rewritten += r.Dump() + "\n";
  RETURN_IF_ERROR(WriteText(fs::path(run_dir_) / "metrics.jsonl", rewritten));
  absl::MutexLock lock(&mu_);
  metrics_ = kept;
  status_.latest_metrics = kept.empty() ? Json() : kept.back();
  return absl::OkStatus();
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
    worker_active_ = true;
    worker_ = std::thread([this] { Work(); });
  }
  WriteStatus();
  return absl::OkStatus();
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
  buffer_.reset();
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
      worker_active_ = false;
    }
    WriteStatus();
  } else {
    buffer_.reset();  // the final checkpoint is written; acting needs only the weights
    Finish(final_state, error);
    absl::MutexLock lock(&mu_);
    worker_active_ = false;
  }
}

absl::Status Run::Iterate() {
  RETURN_IF_ERROR(EnsureBuffer());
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
  const EpsilonSchedule schedule(config_.exploration.epsilon_start,
                                 config_.exploration.epsilon_finish,
                                 config_.exploration.epsilon_anneal_t_env);
  const double epsilon = schedule.At(t_env);
  // The behaviour policy is the centralized network for CADP agents (cadp-reference 3.4).
  const ExecutionMode behaviour =
      cadp ? ExecutionMode::kCentralized : ExecutionMode::kDecentralized;
  ASSIGN_OR_RETURN(auto episodes,
                   runner_->Run(*policy, behaviour, epsilon, explore_rng_, &records_));
  for (size_t i = 0; i < episodes.size(); ++i) {
    buffer_->Insert(records_[i], episodes[i].length);
    t_env += episodes[i].length;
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
  if (buffer_->CanSample(config_.learner.batch_size)) {
    buffer_->Sample(config_.learner.batch_size, sample_rng_, batch_.get());
    const double weight = cadp && phase == Phase::kPruning ? config_.pruning.alpha : 0.0;
    const LearnerStats stats = learner_->Train(*batch_, weight);
    ++window_.learner_steps;
    window_.td_loss += stats.td_loss;
    window_.pruning_loss += stats.pruning_loss;
    window_.grad_norm += stats.grad_norm;
    window_.q_taken += stats.q_taken_mean;
    window_.target += stats.target_mean;
    window_.self_conf += stats.self_confidence;
    PublishSnapshot();
  }
  if (episode - last_target_update_episode_ >= config_.learner.target_update_interval_episodes) {
    learner_->UpdateTargets();
    last_target_update_episode_ = episode;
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
  const EpsilonSchedule schedule(config_.exploration.epsilon_start,
                                 config_.exploration.epsilon_finish,
                                 config_.exploration.epsilon_anneal_t_env);
  const double seconds = std::max(1e-9, absl::ToDoubleSeconds(absl::Now() - window_.start));
  Json record = Json::Object({{"t_env", t_env},
                              {"episode", episode},
                              {"phase", phase == Phase::kPruning ? "pruning" : "advising"},
                              {"epsilon", schedule.At(t_env)}});
  if (window_.episodes > 0) {
    record.Set("train_return_mean", window_.return_sum / window_.episodes);
    record.Set("train_battle_won_mean", static_cast<double>(window_.wins) / window_.episodes);
    record.Set("train_ep_length_mean", window_.length_sum / window_.episodes);
  }
  if (window_.learner_steps > 0) {
    const double n = window_.learner_steps;
    record.Set("td_loss", window_.td_loss / n);
    if (IsCadp(config_)) record.Set("pruning_loss", window_.pruning_loss / n);
    record.Set("grad_norm", window_.grad_norm / n);
    record.Set("q_taken_mean", window_.q_taken / n);
    record.Set("target_mean", window_.target / n);
    if (IsCadp(config_)) record.Set("self_confidence", window_.self_conf / n);
  }
  record.Set("env_steps_per_s", (t_env - window_.t_env_start) / seconds);
  record.Set("learner_steps_per_s", window_.learner_steps / seconds);
  for (const auto& [key, value] : window_.test.members()) record.Set(key, value);
  window_ = Window();
  window_.t_env_start = t_env;
  window_.start = absl::Now();
  {
    std::ofstream out(fs::path(run_dir_) / "metrics.jsonl", std::ios::app);
    out << record.Dump() << "\n";
  }
  {
    absl::MutexLock lock(&mu_);
    metrics_.push_back(record);
    status_.latest_metrics = record;
  }
  AddEvent(RunEvent::Kind::kProgress, record);
  WriteStatus();
  return absl::OkStatus();
}

void Run::PublishSnapshot() {
  std::shared_ptr<const Policy> fresh = learner_->Snapshot();
  absl::MutexLock lock(&mu_);
  snapshot_ = std::move(fresh);
  status_.train_steps = learner_->train_steps();
}

std::shared_ptr<const Policy> Run::policy() const {
  absl::MutexLock lock(&mu_);
  return snapshot_;
}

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
  learner_->Save(&a);
  a.PutInt("last_target_update_episode", last_target_update_episode_);
  a.PutInt("last_test_t", last_test_t_);
  a.PutInt("last_log_t", last_log_t_);
  a.PutInt("tested_once", tested_once_ ? 1 : 0);
  a.PutInt("window.episodes", window_.episodes);
  a.PutInt("window.wins", window_.wins);
  a.PutInt("window.learner_steps", window_.learner_steps);
  a.PutInt("window.t_env_start", window_.t_env_start);
  a.PutDouble("window.return_sum", window_.return_sum);
  a.PutDouble("window.length_sum", window_.length_sum);
  a.PutDouble("window.td_loss", window_.td_loss);
  a.PutDouble("window.pruning_loss", window_.pruning_loss);
  a.PutDouble("window.grad_norm", window_.grad_norm);
  a.PutDouble("window.q_taken", window_.q_taken);
  a.PutDouble("window.target", window_.target);
  a.PutDouble("window.self_conf", window_.self_conf);
  // An evaluation that ran since the last log point goes into the next record; without it a run
  // restored from a checkpoint written in between would log that record without its test fields.
  // Named "window.test.<NN>.<key>": the archive sorts its names, and the index keeps the
  // record's key order, so the restored run writes the very same line.
  const Json::Members& pending = window_.test.members();
  for (size_t i = 0; i < pending.size(); ++i) {
    a.PutDouble(absl::StrFormat("%s%02d.%s", kWindowTestPrefix, i, pending[i].first),
                pending[i].second.number());
  }
  PutRng(&a, "rng.sample", sample_rng_.state());
  PutRng(&a, "rng.explore", explore_rng_.state());
  PutRng(&a, "rng.test", test_rng_.state());
  for (int i = 0; i < runner_->size(); ++i) {
    PutRng(&a, absl::StrCat("rng.env.", i), runner_->env(i).random_state());
  }
  for (int i = 0; i < test_runner_->size(); ++i) {
    PutRng(&a, absl::StrCat("rng.test_env.", i), test_runner_->env(i).random_state());
  }
  // A finished run has released its buffer: its later checkpoints carry none.
  const bool replay = config_.checkpoint.include_replay && buffer_ != nullptr;
  a.PutInt("replay.included", replay ? 1 : 0);
  if (replay) buffer_->Save("replay", &a);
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

absl::Status Run::EnsureBuffer() {
  if (buffer_ != nullptr) return absl::OkStatus();
  try {
    buffer_ = std::make_unique<ReplayBuffer>(config_.learner.buffer_size, spec_);
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "out of memory for the replay buffer (",
        ReplayBuffer::Bytes(config_.learner.buffer_size, spec_) >> 20, " MiB)"));
  }
  return absl::OkStatus();
}

absl::Status Run::LoadCheckpoint(const std::string& path, bool load_replay) {
  ASSIGN_OR_RETURN(nn::TensorArchive a, nn::TensorArchive::ReadFile(path));
  ASSIGN_OR_RETURN(int64_t format, a.GetInt("format"));
  if (format != kCheckpointFormat) {
    return absl::DataLossError(
        absl::StrCat(path, ": checkpoint format ", format, ", expected ", kCheckpointFormat));
  }
  RETURN_IF_ERROR(learner_->Load(a));
  ASSIGN_OR_RETURN(int64_t t_env, a.GetInt("t_env"));
  ASSIGN_OR_RETURN(int64_t episode, a.GetInt("episode"));
  ASSIGN_OR_RETURN(int64_t phase, a.GetInt("phase"));
  ASSIGN_OR_RETURN(int64_t manual, a.GetInt("phase_manual"));
  ASSIGN_OR_RETURN(last_target_update_episode_, a.GetInt("last_target_update_episode"));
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
  ASSIGN_OR_RETURN(window_.td_loss, a.GetDouble("window.td_loss"));
  ASSIGN_OR_RETURN(window_.pruning_loss, a.GetDouble("window.pruning_loss"));
  ASSIGN_OR_RETURN(window_.grad_norm, a.GetDouble("window.grad_norm"));
  ASSIGN_OR_RETURN(window_.q_taken, a.GetDouble("window.q_taken"));
  ASSIGN_OR_RETURN(window_.target, a.GetDouble("window.target"));
  ASSIGN_OR_RETURN(window_.self_conf, a.GetDouble("window.self_conf"));
  for (const auto& [name, entry] : a.entries()) {
    if (!absl::StartsWith(name, kWindowTestPrefix)) continue;
    if (!window_.test.is_object()) window_.test = Json::Object();
    ASSIGN_OR_RETURN(double value, a.GetDouble(name));
    const std::string indexed = name.substr(std::string(kWindowTestPrefix).size());
    window_.test.Set(indexed.substr(indexed.find('.') + 1), value);  // in index order
  }
  ASSIGN_OR_RETURN(auto sample, GetRng(a, "rng.sample"));
  ASSIGN_OR_RETURN(auto explore, GetRng(a, "rng.explore"));
  ASSIGN_OR_RETURN(auto test, GetRng(a, "rng.test"));
  sample_rng_.set_state(sample);
  explore_rng_.set_state(explore);
  test_rng_.set_state(test);
  for (int i = 0; i < runner_->size(); ++i) {
    ASSIGN_OR_RETURN(auto s, GetRng(a, absl::StrCat("rng.env.", i)));
    runner_->env(i).set_random_state(s);
  }
  for (int i = 0; i < test_runner_->size(); ++i) {
    ASSIGN_OR_RETURN(auto s, GetRng(a, absl::StrCat("rng.test_env.", i)));
    test_runner_->env(i).set_random_state(s);
  }
  // Without the replay buffer the run refills it and continues statistically (design 6).
  buffer_.reset();
  ASSIGN_OR_RETURN(int64_t replay, a.GetInt("replay.included"));
  if (replay != 0 && load_replay) {
    RETURN_IF_ERROR(EnsureBuffer());
    RETURN_IF_ERROR(buffer_->Load("replay", a));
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
  RETURN_IF_ERROR(TruncateMetrics(t_env));
  {
    absl::MutexLock lock(&mu_);
    status_.state = RunState::kPaused;
    status_.error.clear();
  }
  WriteStatus();
  return absl::OkStatus();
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

RunStatus Run::status() const {
  absl::MutexLock lock(&mu_);
  return status_;
}

std::vector<Json> Run::Metrics(int64_t since_t_env) const {
  absl::MutexLock lock(&mu_);
  std::vector<Json> out;
  for (const Json& r : metrics_) {
    if (r["t_env"].number() >= since_t_env) out.push_back(r);
  }
  return out;
}

std::vector<RunEvent> Run::Events(int64_t from, absl::Duration timeout, bool* finished) const {
  absl::MutexLock lock(&mu_);
  auto ready = [&]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
    const RunState s = status_.state;
    return static_cast<int64_t>(events_.size()) > from ||
           (s != RunState::kRunning && !worker_active_);
  };
  mu_.AwaitWithTimeout(absl::Condition(&ready), timeout);
  std::vector<RunEvent> out;
  for (int64_t i = std::max<int64_t>(from, 0); i < static_cast<int64_t>(events_.size()); ++i) {
    out.push_back(events_[i]);
  }
  const RunState s = status_.state;
  if (finished != nullptr) {
    *finished = s == RunState::kCompleted || s == RunState::kStopped || s == RunState::kFailed;
  }
  return out;
}

int64_t Run::NextEventSequence() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int64_t>(events_.size());
}

void Run::AddEvent(RunEvent::Kind kind, Json data) {
  absl::MutexLock lock(&mu_);
  RunEvent e;
  e.sequence = static_cast<int64_t>(events_.size());
  e.t_env = status_.t_env;
  e.kind = kind;
  e.data = std::move(data);
  // The log is history and outlives the process (WatchRun from the start after a restart); a
  // failed write costs only that durability.
  std::ofstream out(fs::path(run_dir_) / kEventLog, std::ios::app);
  out << EventLine(e);
  if (!out) CADP_LOG(WARNING) << "run " << run_id_ << ": cannot append to " << kEventLog;
  events_.push_back(std::move(e));
}

void Run::LoadEvents() {
  // Lines in sequence order; a line torn by a crash (the last one) ends the log.
  std::vector<RunEvent> events;
  if (auto text = ReadText(fs::path(run_dir_) / kEventLog); text.ok()) {
    std::istringstream lines(*text);
    std::string line;
    while (std::getline(lines, line)) {
      auto record = Json::Parse(line);
      if (!record.ok()) break;
      const std::optional<RunEvent::Kind> kind = ParseEventKind((*record)["kind"].string());
      if (!kind.has_value() ||
          static_cast<int64_t>((*record)["sequence"].number()) !=
              static_cast<int64_t>(events.size())) {
        break;
      }
      RunEvent e;
      e.sequence = static_cast<int64_t>(events.size());
      e.t_env = static_cast<int64_t>((*record)["t_env"].number());
      e.kind = *kind;
      e.data = (*record)["data"];
      events.push_back(std::move(e));
    }
  }
  // Rewrite what was read so that a torn tail does not precede the events appended from now on.
  std::string rewritten;
  for (const RunEvent& e : events) rewritten += EventLine(e);
  if (absl::Status st = WriteText(fs::path(run_dir_) / kEventLog, rewritten); !st.ok()) {
    CADP_LOG(WARNING) << "run " << run_id_ << ": " << st;
  }
  absl::MutexLock lock(&mu_);
  events_ = std::move(events);
}

void Run::WriteStatus() {
  // One writer at a time, each with a fresh snapshot, so the file ends with the newest status.
  absl::MutexLock file_lock(&status_file_mu_);
  Json s;
  {
    absl::MutexLock lock(&mu_);
    s = Json::Object({{"run_id", status_.run_id},
                      {"preset", status_.preset},
                      {"state", RunStateName(status_.state)},
                      {"phase", PhaseName(status_.phase)},
                      {"phase_manual", status_.phase_manual},
                      {"t_env", status_.t_env},
                      {"episode", status_.episode},
                      {"created_at", status_.created_at},
                      {"error", status_.error},
                      {"latest_checkpoint_t_env", status_.latest_checkpoint_t_env}});
  }
  if (absl::Status st = WriteText(fs::path(run_dir_) / "status.json", s.Dump(2) + "\n"); !st.ok()) {
    CADP_LOG(WARNING) << "run " << run_id_ << ": " << st;
  }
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
