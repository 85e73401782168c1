// Helpers shared by the files of Run (run.cc: creation and the loop; run_evaluation.cc:
// evaluation and logging; run_checkpoint.cc: checkpoint I/O; run_files.cc: the run folder's
// status, metrics and event files). Private to core/runtime/run*.cc.
#ifndef CADP_CORE_RUNTIME_RUN_INTERNAL_H_
#define CADP_CORE_RUNTIME_RUN_INTERNAL_H_

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/agents/policy.h"
#include "core/envs/environment.h"
#include "core/nn/serialize.h"
#include "core/runtime/run.h"
#include "core/util/rng.h"

namespace cadp::run_internal {

namespace fs = std::filesystem;

inline constexpr int64_t kCheckpointFormat = 1;
// Checkpoint entries of the evaluation fields not yet logged (absent in older checkpoints, which
// then restore without them, as before).
inline constexpr char kWindowTestPrefix[] = "window.test.";
// Seeds of the evaluation environments, apart from the training environments' seed + i.
inline constexpr uint64_t kTestSeedOffset = 100000;
inline constexpr uint64_t kEvaluateSeedOffset = 200000;

inline constexpr const char* kEventLog = "events.jsonl";

const char* EventKindName(RunEvent::Kind kind);
std::string EventLine(const RunEvent& e);
std::optional<RunEvent::Kind> ParseEventKind(const std::string& name);

// Writes through a temporary file and a rename, so a reader never sees half a file.
absl::Status WriteText(const fs::path& path, const std::string& text);
absl::StatusOr<std::string> ReadText(const fs::path& path);
absl::StatusOr<RunState> ParseRunState(const std::string& name);
std::string NowRfc3339();
absl::StatusOr<std::vector<std::unique_ptr<Environment>>> MakeEnvs(const RunConfig& c, int count,
                                                                   uint64_t seed);
const char* ModeName(ExecutionMode m);

}  // namespace cadp::run_internal

#endif  // CADP_CORE_RUNTIME_RUN_INTERNAL_H_
