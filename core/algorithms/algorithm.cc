#include "core/algorithms/algorithm.h"

#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

// Function-local: registrations run during static initialization, in any order of files.
std::map<std::string, AlgorithmType, std::less<>>& Registry() {
  static auto* registry = new std::map<std::string, AlgorithmType, std::less<>>();
  return *registry;
}

}  // namespace

bool RegisterAlgorithm(AlgorithmType type) {
  CADP_CHECK(!type.name.empty()) << "an algorithm needs a name";
  CADP_CHECK(type.create) << "algorithm " << type.name << " has no create function";
  const std::string name = type.name;
  CADP_CHECK(Registry().emplace(name, std::move(type)).second)
      << "algorithm " << name << " registered twice";
  return true;
}

const AlgorithmType* FindAlgorithmType(absl::string_view name) {
  auto it = Registry().find(name);
  return it == Registry().end() ? nullptr : &it->second;
}

std::vector<const AlgorithmType*> AlgorithmTypes() {
  std::vector<const AlgorithmType*> out;
  for (const auto& [name, type] : Registry()) out.push_back(&type);
  return out;
}

std::string KnownAlgorithmNames() {
  std::vector<std::string> names;
  for (const auto& [name, type] : Registry()) names.push_back(name);
  return absl::StrJoin(names, ", ");
}

absl::StatusOr<std::unique_ptr<Algorithm>> CreateAlgorithm(const AlgorithmSetup& setup) {
  const AlgorithmType* type = FindAlgorithmType(setup.learner.name);
  if (type == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat("learner.name: '", setup.learner.name,
                                                   "' is not a registered algorithm (",
                                                   KnownAlgorithmNames(), ")"));
  }
  if (type->validate) RETURN_IF_ERROR(type->validate(setup));
  return type->create(setup);
}

}  // namespace cadp
