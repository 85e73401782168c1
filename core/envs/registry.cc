#include "core/envs/registry.h"

#include <algorithm>
#include <cmath>

#include "absl/base/call_once.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/mutex.h"
#include "core/envs/combat/combat_env.h"
#include "core/envs/football/football_env.h"
#include "core/envs/matrix/matrix_games.h"
#include "core/util/logging.h"

namespace cadp {
namespace {

struct Entry {
  ScenarioInfo info;
  EnvironmentFactory factory;
};

struct Registry {
  absl::Mutex mu;
  std::map<std::string, Entry, std::less<>> entries ABSL_GUARDED_BY(mu);
};

// The storage alone; RegisterEnvironment writes here.
Registry& Storage() {
  static Registry* registry = new Registry();
  return *registry;
}

// The storage with the built-in families registered (once). See the header for why this is
// explicit rather than static self-registration.
Registry& Builtins() {
  static absl::once_flag once;
  absl::call_once(once, [] {
    RegisterMatrixScenarios();
    RegisterCombatScenarios();
    RegisterFootballScenarios();
  });
  return Storage();
}

absl::Status BadValue(absl::string_view name, absl::string_view value, absl::string_view expected) {
  return absl::InvalidArgumentError(
      absl::StrCat("option ", name, "='", value, "' is not ", expected));
}

}  // namespace

absl::StatusOr<int> EnvironmentOptions::GetInt(absl::string_view name, int fallback) const {
  auto it = values_.find(std::string(name));
  if (it == values_.end()) return fallback;
  int v;
  if (!absl::SimpleAtoi(it->second, &v)) return BadValue(name, it->second, "an integer");
  return v;
}

absl::StatusOr<double> EnvironmentOptions::GetDouble(absl::string_view name,
                                                     double fallback) const {
  auto it = values_.find(std::string(name));
  if (it == values_.end()) return fallback;
  double v;
  if (!absl::SimpleAtod(it->second, &v) || !std::isfinite(v)) {
    return BadValue(name, it->second, "a finite number");
  }
  return v;
}

absl::StatusOr<bool> EnvironmentOptions::GetBool(absl::string_view name, bool fallback) const {
  auto it = values_.find(std::string(name));
  if (it == values_.end()) return fallback;
  const std::string v = absl::AsciiStrToLower(it->second);
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  return BadValue(name, it->second, "a boolean (true/false)");
}

std::string EnvironmentOptions::GetString(absl::string_view name,
                                          absl::string_view fallback) const {
  auto it = values_.find(std::string(name));
  return it == values_.end() ? std::string(fallback) : it->second;
}

void RegisterEnvironment(ScenarioInfo info, EnvironmentFactory factory) {
  Registry& r = Storage();
  absl::MutexLock lock(&r.mu);
  std::string name = info.name;
  CADP_CHECK(!r.entries.contains(name)) << "scenario registered twice: " << name;
  r.entries.emplace(std::move(name), Entry{std::move(info), std::move(factory)});
}

absl::Status TryRegisterEnvironment(ScenarioInfo info, EnvironmentFactory factory) {
  Registry& r = Builtins();
  absl::MutexLock lock(&r.mu);
  std::string name = info.name;
  if (r.entries.contains(name)) {
    return absl::AlreadyExistsError(absl::StrCat("scenario ", name, " is already registered"));
  }
  r.entries.emplace(std::move(name), Entry{std::move(info), std::move(factory)});
  return absl::OkStatus();
}

bool UnregisterEnvironment(absl::string_view name) {
  Registry& r = Builtins();
  absl::MutexLock lock(&r.mu);
  auto it = r.entries.find(name);
  if (it == r.entries.end()) return false;
  r.entries.erase(it);
  return true;
}

absl::StatusOr<std::unique_ptr<Environment>> MakeEnvironment(absl::string_view name,
                                                             const EnvironmentOptions& options,
                                                             uint64_t seed) {
  EnvironmentFactory factory;
  {
    Registry& r = Builtins();
    absl::MutexLock lock(&r.mu);
    auto it = r.entries.find(name);
    if (it == r.entries.end()) {
      return absl::NotFoundError(
          absl::StrCat("unknown scenario '", name, "'; ListScenarios names the registered ones"));
    }
    const std::vector<OptionInfo>& accepted = it->second.info.options;
    for (const auto& [key, value] : options.values()) {
      bool known = std::any_of(accepted.begin(), accepted.end(),
                               [&](const OptionInfo& o) { return o.name == key; });
      if (!known) {
        std::vector<std::string> names;
        for (const OptionInfo& o : accepted) names.push_back(o.name);
        return absl::InvalidArgumentError(absl::StrCat(
            "scenario ", name, " has no option '", key,
            "'; accepted: ", names.empty() ? std::string("(none)") : absl::StrJoin(names, ", ")));
      }
    }
    factory = it->second.factory;
  }
  return factory(options, seed);
}

std::vector<ScenarioInfo> ListScenarios() {
  Registry& r = Builtins();
  absl::MutexLock lock(&r.mu);
  std::vector<ScenarioInfo> out;
  out.reserve(r.entries.size());
  for (const auto& [name, entry] : r.entries) out.push_back(entry.info);
  return out;
}

absl::StatusOr<ScenarioInfo> FindScenario(absl::string_view name) {
  Registry& r = Builtins();
  absl::MutexLock lock(&r.mu);
  auto it = r.entries.find(name);
  if (it == r.entries.end())
    return absl::NotFoundError(absl::StrCat("unknown scenario '", name, "'"));
  return it->second.info;
}

}  // namespace cadp
