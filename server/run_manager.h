// RunManager: the training runs a server owns, by id, persisted under <data_dir>/runs/<run_id>/.
//
// On start (LoadExisting) it opens every run directory; runs that were RUNNING when the server
// died come back PAUSED at their latest checkpoint. At most `max_runs` runs are RUNNING at once
// (Start/Resume beyond that is RESOURCE_EXHAUSTED). PauseAll() checkpoints and pauses every
// running run (SIGTERM). A run paused by a hosted environment's fault resumes by itself when a
// host registers its scenario again (core/envs/remote/remote_env.h).
//
// Thread-safety: safe for concurrent use.
#ifndef CADP_SERVER_RUN_MANAGER_H_
#define CADP_SERVER_RUN_MANAGER_H_

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "core/runtime/run.h"
#include "core/util/json.h"

namespace cadp {

class RunManager {
 public:
  // max_run_memory_bytes: Run::Create's admission limit (0: none).
  RunManager(std::string data_dir, int max_runs, int64_t max_run_memory_bytes);
  ~RunManager();
  RunManager(const RunManager&) = delete;
  RunManager& operator=(const RunManager&) = delete;

  // Opens the runs stored in data_dir; a run that cannot be opened is logged and skipped.
  void LoadExisting();

  // A run from `preset` for the scenario in `partial` (or overrides["scenario"]), with `partial`
  // (a RunConfig as JSON, only the fields to change) merged over the preset, then `overrides`
  // (field path -> value). NOT_FOUND (preset, scenario), INVALID_ARGUMENT (a bad field, named).
  absl::StatusOr<std::shared_ptr<Run>> Create(const std::string& preset, const Json& partial,
                                              const std::map<std::string, std::string>& overrides,
                                              bool start);
  absl::StatusOr<std::shared_ptr<Run>> Get(const std::string& run_id) const;
  // Oldest first.
  std::vector<std::shared_ptr<Run>> List() const;
  absl::Status Start(const std::string& run_id);
  absl::Status Resume(const std::string& run_id);
  // Stops the run and deletes its directory.
  absl::Status Delete(const std::string& run_id);
  // Pauses (with a checkpoint) every running run; for shutdown.
  void PauseAll();

 private:
  absl::Status CheckCapacity() const ABSL_SHARED_LOCKS_REQUIRED(mu_);
  // Resumes the runs that wait for a host of `scenario` (called when one registers).
  void ResumeHosted(const std::string& scenario);

  const std::string data_dir_;
  const int max_runs_;
  const int64_t max_run_memory_bytes_;
  mutable absl::Mutex mu_;
  std::map<std::string, std::shared_ptr<Run>> runs_ ABSL_GUARDED_BY(mu_);
  std::vector<std::string> order_ ABSL_GUARDED_BY(mu_);
  int64_t next_id_ ABSL_GUARDED_BY(mu_) = 1;
  int host_listener_ = -1;
};

}  // namespace cadp

#endif  // CADP_SERVER_RUN_MANAGER_H_
