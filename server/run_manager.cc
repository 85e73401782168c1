#include "server/run_manager.h"

#include <algorithm>
#include <filesystem>
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "core/envs/registry.h"
#include "core/envs/remote/remote_env.h"
#include "core/runtime/presets.h"
#include "core/util/file_io.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace fs = std::filesystem;

RunManager::RunManager(std::string data_dir, int max_runs, int64_t max_run_memory_bytes)
    : data_dir_(std::move(data_dir)),
      max_runs_(max_runs),
      max_run_memory_bytes_(max_run_memory_bytes) {
  host_listener_ = AddHostAttachListener([this](const std::string& name) { ResumeHosted(name); });
}

RunManager::~RunManager() {
  RemoveHostAttachListener(host_listener_);
  PauseAll();
}

void RunManager::ResumeHosted(const std::string& scenario) {
  std::vector<std::shared_ptr<Run>> waiting;
  for (const std::shared_ptr<Run>& run : List()) {
    if (run->waiting_for_host() == scenario) waiting.push_back(run);
  }
  for (const std::shared_ptr<Run>& run : waiting) {
    const std::string id = run->status().run_id;
    if (absl::Status st = Resume(id); st.ok()) {
      CADP_LOG(INFO) << "run " << id << " resumed: a host of " << scenario << " registered";
    } else {
      CADP_LOG(WARNING) << "run " << id << " waits for " << scenario << " but cannot resume: "
                        << st;
    }
  }
}

void RunManager::LoadExisting() {
  const fs::path root = fs::path(data_dir_) / "runs";
  std::vector<std::pair<std::string, std::string>> found;  // (created_at, id)
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(root, ec)) {
    if (!entry.is_directory() || !fs::exists(entry.path() / "config.json")) continue;
    found.emplace_back("", entry.path().filename().string());
  }
  std::vector<std::shared_ptr<Run>> opened;
  for (const auto& [unused, id] : found) {
    auto run = Run::Open(id, (root / id).string());
    if (!run.ok()) {
      CADP_LOG(WARNING) << "skipping run " << id << ": " << run.status();
      continue;
    }
    opened.push_back(std::shared_ptr<Run>(std::move(run).value()));
  }
  std::sort(opened.begin(), opened.end(), [](const auto& a, const auto& b) {
    return a->status().created_at < b->status().created_at;
  });
  absl::MutexLock lock(&mu_);
  for (auto& run : opened) {
    const std::string id = run->status().run_id;
    int64_t n;
    if (absl::SimpleAtoi(absl::StripPrefix(id, "run-"), &n)) next_id_ = std::max(next_id_, n + 1);
    CADP_LOG(INFO) << "run " << id << ": " << RunStateName(run->status().state) << " at t_env "
                   << run->status().t_env;
    order_.push_back(id);
    runs_.emplace(id, std::move(run));
  }
}

absl::Status RunManager::CheckCapacity() const {
  int running = 0;
  for (const auto& [id, run] : runs_) running += run->status().state == RunState::kRunning;
  if (running >= max_runs_) {
    return absl::ResourceExhaustedError(
        absl::StrCat(running, " runs are running, the server's limit (--max_runs=", max_runs_,
                     "); pause or stop one first"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<Run>> RunManager::Create(
    const std::string& preset, const Json& partial,
    const std::map<std::string, std::string>& overrides, bool start) {
  std::string scenario = partial["scenario"].is_null() ? "" : partial["scenario"].string();
  if (auto it = overrides.find("scenario"); it != overrides.end()) scenario = it->second;
  if (scenario.empty()) {
    return absl::InvalidArgumentError(
        "scenario: a run needs one (config.scenario or overrides {\"scenario\": ...})");
  }
  RETURN_IF_ERROR(FindScenario(scenario).status());
  ASSIGN_OR_RETURN(const RunConfig preset_config,
                   PresetConfig(preset.empty() ? "qmix_cadp" : preset, scenario));
  RunConfig config = preset_config;
  RETURN_IF_ERROR(ApplyRunConfigJson(&config, partial));
  std::set<std::string> set_paths = RunConfigJsonPaths(partial);
  for (const auto& [path, value] : overrides) {
    RETURN_IF_ERROR(SetRunConfigField(&config, path, value));
    set_paths.insert(path);
  }
  // The same resolution as cadp-train's: a shortened t_max scales T and the epsilon anneal the
  // caller left to the preset (the run's config, returned and stored, holds the result).
  const std::vector<RescaledField> rescaled =
      ResolveScheduleForTMax(preset_config, set_paths, &config);
  if (!rescaled.empty()) {
    CADP_LOG(INFO) << "CreateRun: t_max " << config.t_max << " rescaled "
                   << DescribeRescaledFields(rescaled, preset_config);
  }
  RETURN_IF_ERROR(ValidateRunConfig(config));
  std::string id;
  {
    absl::MutexLock lock(&mu_);
    if (start) RETURN_IF_ERROR(CheckCapacity());
    id = absl::StrCat("run-", next_id_++);
  }
  auto created = Run::Create(id, config, (fs::path(data_dir_) / "runs" / id).string(),
                             preset.empty() ? "qmix_cadp" : preset, max_run_memory_bytes_);
  // Run::Create's own RESOURCE_EXHAUSTED is the memory estimate; a full disk says so itself.
  if (absl::IsResourceExhausted(created.status()) && !IsStorageError(created.status())) {
    return absl::ResourceExhaustedError(
        absl::StrCat(created.status().message(), " (the server's --max_run_memory_mb)"));
  }
  if (!created.ok()) return created.status();
  std::shared_ptr<Run> run(*std::move(created));
  absl::MutexLock lock(&mu_);
  runs_.emplace(id, run);
  order_.push_back(id);
  if (start) {
    if (absl::Status st = CheckCapacity(); !st.ok()) return st;
    RETURN_IF_ERROR(run->Start());
  }
  return run;
}

absl::StatusOr<std::shared_ptr<Run>> RunManager::Get(const std::string& run_id) const {
  absl::MutexLock lock(&mu_);
  auto it = runs_.find(run_id);
  if (it == runs_.end()) return absl::NotFoundError(absl::StrCat("unknown run '", run_id, "'"));
  return it->second;
}

std::vector<std::shared_ptr<Run>> RunManager::List() const {
  absl::MutexLock lock(&mu_);
  std::vector<std::shared_ptr<Run>> out;
  for (const std::string& id : order_) out.push_back(runs_.at(id));
  return out;
}

absl::Status RunManager::Start(const std::string& run_id) {
  ASSIGN_OR_RETURN(auto run, Get(run_id));
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(CheckCapacity());
  return run->Start();
}

absl::Status RunManager::Resume(const std::string& run_id) {
  ASSIGN_OR_RETURN(auto run, Get(run_id));
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(CheckCapacity());
  return run->Resume();
}

absl::Status RunManager::Delete(const std::string& run_id) {
  std::shared_ptr<Run> run;
  {
    absl::MutexLock lock(&mu_);
    auto it = runs_.find(run_id);
    if (it == runs_.end()) return absl::NotFoundError(absl::StrCat("unknown run '", run_id, "'"));
    run = it->second;
    runs_.erase(it);
    order_.erase(std::remove(order_.begin(), order_.end(), run_id), order_.end());
  }
  const RunState state = run->status().state;
  if (state == RunState::kRunning || state == RunState::kPaused || state == RunState::kCreated) {
    run->Stop().IgnoreError();
  }
  run->Wait();
  const std::string dir = run->run_dir();
  run.reset();
  std::error_code ec;
  fs::remove_all(dir, ec);
  return absl::OkStatus();
}

void RunManager::PauseAll() {
  for (const auto& run : List()) {
    if (run->status().state == RunState::kRunning) {
      if (absl::Status st = run->Pause(); !st.ok()) {
        CADP_LOG(WARNING) << "pausing " << run->status().run_id << ": " << st;
      }
    }
  }
}

}  // namespace cadp
