#include "core/nn/parameter.h"

#include "absl/strings/str_cat.h"

namespace cadp::nn {

std::string JoinName(absl::string_view prefix, absl::string_view name) {
  if (prefix.empty()) return std::string(name);
  if (name.empty()) return std::string(prefix);
  return absl::StrCat(prefix, ".", name);
}

}  // namespace cadp::nn
