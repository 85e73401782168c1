// Run: the run folder's files (status.json, metrics.jsonl, events.jsonl).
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
#include "core/learners/q_learner.h"
#include "core/mixers/registry.h"
#include "core/nn/serialize.h"
#include "core/rollout/episode_runner.h"
#include "core/rollout/exploration.h"
#include "core/rollout/replay_buffer.h"
#include "core/util/file_io.h"
#include "core/util/logging.h"
#include "core/util/parallel.h"
#include "core/runtime/run_internal.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace run_internal {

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

absl::Status WriteText(const fs::path& path, const std::string& text) {
  // One writer per file at a time (WriteStatus serializes status.json's; the others are written
  // by whoever holds the run exclusively), so one temporary name per file suffices. Not fsynced:
  // what these files must survive is the process ending, which the rename covers.
  return WriteFileAtomically(path.string(), text, /*sync=*/false);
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

}  // namespace run_internal

namespace fs = std::filesystem;
using run_internal::EventLine;
using run_internal::kEventLog;
using run_internal::ParseEventKind;
using run_internal::ReadText;
using run_internal::WriteText;

void Run::TruncateMetrics(int64_t t_env) {
  // Records logged after the checkpoint are logged again when the run continues. The file is
  // rewritten only when it holds such records or a line torn by a crash, so that opening a run on
  // a full disk writes nothing; a rewrite that fails is retried before the next record.
  std::vector<Json> kept;
  bool rewrite = false;
  if (auto text = ReadText(fs::path(run_dir_) / "metrics.jsonl"); text.ok()) {
    std::istringstream lines(*text);
    std::string line;
    while (std::getline(lines, line)) {
      auto record = Json::Parse(line);
      if (record.ok() && (*record)["t_env"].number() <= t_env) {
        kept.push_back(*std::move(record));
      } else {
        rewrite = true;
      }
    }
    rewrite = rewrite || (!text->empty() && text->back() != '\n');
  }
  {
    absl::MutexLock lock(&mu_);
    metrics_ = kept;
    status_.latest_metrics = kept.empty() ? Json() : kept.back();
  }
  metrics_file_stale_ = rewrite;
  if (rewrite) {
    if (absl::Status st = WriteMetricsRecord(nullptr); !st.ok()) {
      CADP_LOG(WARNING) << "run " << run_id_ << ": " << st << " (retried before the next record)";
    }
  }
}

absl::Status Run::WriteMetricsRecord(const Json* record) {
  const std::string path = (fs::path(run_dir_) / "metrics.jsonl").string();
  if (!metrics_file_stale_) {
    if (record == nullptr) return absl::OkStatus();
    absl::Status st = AppendToFile(path, record->Dump() + "\n");
    if (!st.ok()) metrics_file_stale_ = true;  // the record stays in memory; the file catches up
    return st;
  }
  // The records in memory (the record included) are the log; the file is rewritten from them.
  std::string text;
  {
    absl::MutexLock lock(&mu_);
    for (const Json& r : metrics_) text += r.Dump() + "\n";
  }
  RETURN_IF_ERROR(WriteFileAtomically(path, text, /*sync=*/false));
  metrics_file_stale_ = false;
  return absl::OkStatus();
}

RunStatus Run::status() const {
  absl::MutexLock lock(&mu_);
  return status_;
}

std::vector<Json> Run::Metrics(int64_t since_t_env, size_t limit) const {
  absl::MutexLock lock(&mu_);
  // Records are in t_env order: the first one at or after `since_t_env`, and the newest `limit`.
  auto first = std::lower_bound(
      metrics_.begin(), metrics_.end(), since_t_env,
      [](const Json& r, int64_t t) { return r["t_env"].number() < static_cast<double>(t); });
  if (limit > 0 && static_cast<size_t>(metrics_.end() - first) > limit) {
    first = metrics_.end() - static_cast<std::ptrdiff_t>(limit);
  }
  return std::vector<Json>(first, metrics_.end());
}

std::vector<RunEvent> Run::Events(int64_t from, absl::Duration timeout, bool* finished,
                                  size_t limit) const {
  absl::MutexLock lock(&mu_);
  auto ready = [&]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
    const RunState s = status_.state;
    return static_cast<int64_t>(events_.size()) > from ||
           (s != RunState::kRunning && !worker_active_);
  };
  mu_.AwaitWithTimeout(absl::Condition(&ready), timeout);
  std::vector<RunEvent> out;
  for (size_t i = static_cast<size_t>(std::max<int64_t>(from, 0));
       i < events_.size() && out.size() < limit; ++i) {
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
  events_.push_back(std::move(e));
  // The log is history and outlives the process (WatchRun from the start after a restart); a
  // failed write costs only that durability until the next event rewrites the file.
  if (absl::Status st = WriteEventLog(); !st.ok()) {
    CADP_LOG(WARNING) << "run " << run_id_ << ": " << st;
  }
}

absl::Status Run::WriteEventLog() {
  const std::string path = (fs::path(run_dir_) / kEventLog).string();
  if (!events_file_stale_) {
    if (events_.empty()) return absl::OkStatus();
    absl::Status st = AppendToFile(path, EventLine(events_.back()));
    if (!st.ok()) events_file_stale_ = true;
    return st;
  }
  std::string text;
  for (const RunEvent& e : events_) text += EventLine(e);
  RETURN_IF_ERROR(WriteFileAtomically(path, text, /*sync=*/false));
  events_file_stale_ = false;
  return absl::OkStatus();
}

void Run::LoadEvents() {
  // Lines in sequence order; a line torn by a crash (the last one) ends the log.
  std::vector<RunEvent> events;
  bool torn = false;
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
    size_t whole = 0;
    for (const RunEvent& e : events) whole += EventLine(e).size();
    torn = whole != text->size();
  }
  absl::MutexLock lock(&mu_);
  events_ = std::move(events);
  // Rewrite what was read so that a torn tail does not precede the events appended from now on
  // (on a full disk: before the next event).
  events_file_stale_ = torn;
  if (torn) {
    if (absl::Status st = WriteEventLog(); !st.ok()) {
      CADP_LOG(WARNING) << "run " << run_id_ << ": " << st << " (retried with the next event)";
    }
  }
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

}  // namespace cadp
