// RunConfig: one training run's whole configuration (design section 2), with field paths.
//
// Every field has a path ("agent.hidden_dim", "pruning.start_t_env", "env_options.sight_range")
// used by `cadp-train --set PATH=VALUE`, by CreateRun's overrides, and by JSON config files,
// whose nesting follows the paths. Enum values accept the proto names people type in JSON
// ("AGENT_KIND_CADP") and the short forms ("cadp"). ToJson writes the proto JSON form of
// cadp.v1.RunConfig with its field names, so the server converts with protobuf's JSON parser.
//
// A value type; not thread-safe.
//
// Example:
//   ASSIGN_OR_RETURN(RunConfig config, PresetConfig("qmix_cadp", "combat/3m"));
//   RETURN_IF_ERROR(SetRunConfigField(&config, "pruning.alpha", "1.0"));
//   RETURN_IF_ERROR(ValidateRunConfig(config));
#ifndef CADP_CORE_RUNTIME_RUN_CONFIG_H_
#define CADP_CORE_RUNTIME_RUN_CONFIG_H_

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "core/agents/agent_config.h"
#include "core/learners/learner_config.h"
#include "core/mixers/mixer_config.h"
#include "core/rollout/exploration.h"
#include "core/util/json.h"

namespace cadp {

struct EvaluationConfig {
  int64_t test_interval = 10000;  // env steps between evaluations
  int test_episodes = 32;         // greedy episodes per mode
};

struct RunnerConfig {
  int parallel_envs = 1;  // environments stepped together by the runner
};

struct CheckpointConfig {
  int64_t interval_t_env = 0;  // 0: only on demand, on pause/stop and at the end
  int keep = 3;
  bool include_replay = false;  // with the buffer, a restored run continues bit-exactly
};

struct RunConfig {
  std::string scenario;
  std::map<std::string, std::string> env_options;
  uint64_t seed = 1;
  int64_t t_max = 1050000;
  AgentConfig agent;
  MixerConfig mixer;
  LearnerConfig learner;
  ExplorationConfig exploration;
  PruningConfig pruning;
  EvaluationConfig evaluation;
  RunnerConfig runner;
  CheckpointConfig checkpoint;
  int64_t log_interval_t_env = 10000;
};

// Sets the field at `path` from its text form. INVALID_ARGUMENT names the path and what it
// accepts (an unknown path lists the known ones).
absl::Status SetRunConfigField(RunConfig* config, absl::string_view path, absl::string_view value);

// Applies "PATH=VALUE" (cadp-train --set).
absl::Status ApplyRunConfigOverride(RunConfig* config, absl::string_view assignment);

// Applies every leaf of a JSON object as a field path ({"agent": {"hidden_dim": 64}} sets
// agent.hidden_dim; env_options is a map of strings).
absl::Status ApplyRunConfigJson(RunConfig* config, const Json& json);

// The config as proto JSON of cadp.v1.RunConfig (field names, enum value names).
Json RunConfigToJson(const RunConfig& config);

// Checks ranges and combinations (INVALID_ARGUMENT naming the field).
absl::Status ValidateRunConfig(const RunConfig& config);

// All field paths, in declaration order (env_options.* excluded).
std::vector<std::string> RunConfigFieldPaths();

// One schedule field that resolution rescaled to a shortened t_max.
struct RescaledField {
  std::string path;      // "pruning.start_t_env" or "exploration.epsilon_anneal_t_env"
  int64_t preset_value;  // the preset's value, meant for the preset's t_max
  int64_t value;         // the value the run uses
};

// Resolution of a shortened run (the last step after a preset and the caller's fields are
// applied, in CreateRun, cadp-train and so bench/campaign.py alike): when `config->t_max` is
// below `preset.t_max` (the preset's config for the same scenario), each schedule field that
// belongs to the preset's budget, pruning.start_t_env (the paper's T) and
// exploration.epsilon_anneal_t_env, that is not in `set_paths` (the field paths the caller set
// explicitly, in any layer) becomes round(preset value * t_max / preset.t_max), so a shortened run
// still reaches its pruning phase at the same fraction of its budget and explores for the same
// fraction; otherwise a 40k-step qmix_cadp run on 3m would end before T = 150k and leave CADP(D)
// untrained. A longer t_max keeps the preset's values: T and the anneal are absolute step counts
// in PyMARL and in the paper's configs, and a longer run reaches them anyway. Returns what changed
// (empty when nothing did).
//
// Example:
//   RunConfig preset = *PresetConfig("qmix_cadp", "combat/3m");  // t_max 400k, T 150k
//   RunConfig c = preset;
//   c.t_max = 40000;
//   ResolveScheduleForTMax(preset, {"t_max"}, &c);  // c.pruning.start_t_env == 15000
std::vector<RescaledField> ResolveScheduleForTMax(const RunConfig& preset,
                                                  const std::set<std::string>& set_paths,
                                                  RunConfig* config);

// The field paths a JSON config object sets (its leaves, "agent.hidden_dim"; "env_options.<name>"
// for scenario options), for ResolveScheduleForTMax's set_paths.
std::set<std::string> RunConfigJsonPaths(const Json& json);

// "pruning.start_t_env=15000 (preset 150000 at t_max 400000)", one per field, joined by ", ".
std::string DescribeRescaledFields(const std::vector<RescaledField>& fields,
                                   const RunConfig& preset);

// Whether the agent exchanges advice (a CADP agent): then runs log C and D evaluations.
inline bool IsCadp(const RunConfig& config) { return config.agent.kind == AgentKind::kCadp; }

}  // namespace cadp

#endif  // CADP_CORE_RUNTIME_RUN_CONFIG_H_
