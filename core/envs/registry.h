// The scenario registry: environments are created by name, e.g. "combat/5m_vs_6m".
//
// Each environment family registers its scenarios from its own Register*Scenarios() function
// (called once, on first use of the registry, from registry.cc). Registration is explicit rather
// than by static initializers because objects of a static library that nothing references are
// dropped by the linker, and a scenario would then silently vanish from some binaries.
//
// Options are string key/value pairs (as they arrive over gRPC); each scenario lists the options
// it accepts, and an unknown key or a bad value is INVALID_ARGUMENT naming the accepted ones.
//
// Thread-safety: all functions are safe for concurrent use.
//
// Example:
//   ASSIGN_OR_RETURN(std::unique_ptr<Environment> env,
//                    MakeEnvironment("matrix/climbing", EnvironmentOptions(), /*seed=*/1));
#ifndef CADP_CORE_ENVS_REGISTRY_H_
#define CADP_CORE_ENVS_REGISTRY_H_

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/envs/environment.h"

namespace cadp {

// One option a scenario accepts.
struct OptionInfo {
  std::string name;
  std::string default_value;
  std::string description;
};

// Options for creating an environment: string values parsed on request by the typed getters.
class EnvironmentOptions {
 public:
  EnvironmentOptions() = default;
  explicit EnvironmentOptions(std::map<std::string, std::string> values)
      : values_(std::move(values)) {}

  bool Has(absl::string_view name) const { return values_.contains(std::string(name)); }
  // Each getter returns `fallback` when the option is absent and INVALID_ARGUMENT naming the
  // option when its value does not parse.
  absl::StatusOr<int> GetInt(absl::string_view name, int fallback) const;
  absl::StatusOr<double> GetDouble(absl::string_view name, double fallback) const;
  // Accepts true/false/1/0 (case-insensitive).
  absl::StatusOr<bool> GetBool(absl::string_view name, bool fallback) const;
  std::string GetString(absl::string_view name, absl::string_view fallback) const;

  const std::map<std::string, std::string>& values() const { return values_; }

 private:
  std::map<std::string, std::string> values_;
};

using EnvironmentFactory = std::function<absl::StatusOr<std::unique_ptr<Environment>>(
    const EnvironmentOptions& options, uint64_t seed)>;

struct ScenarioInfo {
  std::string name;         // "family/scenario"
  std::string description;  // one line
  std::vector<OptionInfo> options;
  // The scenario's spec when it is known without creating an environment (a hosted scenario,
  // whose environments take a host's slot); unset for the built-in families.
  std::optional<EnvironmentSpec> spec;
};

// Adds a scenario; called by the families' Register*Scenarios functions. A second registration
// of the same name is a programming error and aborts.
void RegisterEnvironment(ScenarioInfo info, EnvironmentFactory factory);

// Adds a scenario at run time (a client-hosted one, core/envs/remote/): ALREADY_EXISTS when the
// name is taken. UnregisterEnvironment removes it again (environments already made live on);
// false when no such scenario was registered.
absl::Status TryRegisterEnvironment(ScenarioInfo info, EnvironmentFactory factory);
bool UnregisterEnvironment(absl::string_view name);

// Creates scenario `name` with `options` and random seed `seed`. NOT_FOUND for an unknown name,
// INVALID_ARGUMENT for an unknown option or a bad value.
absl::StatusOr<std::unique_ptr<Environment>> MakeEnvironment(absl::string_view name,
                                                             const EnvironmentOptions& options,
                                                             uint64_t seed);

// All registered scenarios, sorted by name.
std::vector<ScenarioInfo> ListScenarios();

// The registered scenario `name`, or NOT_FOUND.
absl::StatusOr<ScenarioInfo> FindScenario(absl::string_view name);

}  // namespace cadp

#endif  // CADP_CORE_ENVS_REGISTRY_H_
