// Presets: named RunConfigs that mirror the CADP paper (appendix B) and the authors' configs
// (cadp-reference section 5): qmix_cadp, vdn_cadp, qplex_cadp, and the baselines qmix, vdn,
// qplex, iql, ow_qmix, cw_qmix and qtran (the last three with their own published configs,
// baselines-vd-pg.md sections 2 and 3). Per-scenario values follow the paper where it speaks
// (docs/algorithms.md lists every value and where it comes from); every field stays overridable.
//
// Thread-safety: safe for concurrent use (pure functions).
//
// Example:
//   ASSIGN_OR_RETURN(RunConfig c, PresetConfig("qmix_cadp", "combat/5m_vs_6m"));
//   // c.pruning.alpha == 1.0 (the paper's value for 5m_vs_6m)
#ifndef CADP_CORE_RUNTIME_PRESETS_H_
#define CADP_CORE_RUNTIME_PRESETS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/runtime/run_config.h"

namespace cadp {

struct PresetInfo {
  std::string name;
  std::string description;
};

std::vector<PresetInfo> ListPresets();

// The preset's config for `scenario` (may be empty: scenario-specific values then do not apply
// and the scenario must be set later). NOT_FOUND for an unknown preset.
absl::StatusOr<RunConfig> PresetConfig(absl::string_view preset, absl::string_view scenario);

}  // namespace cadp

#endif  // CADP_CORE_RUNTIME_PRESETS_H_
