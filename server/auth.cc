#include "server/auth.h"

#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace cadp {
namespace {

constexpr size_t kMinTokenLength = 16;

// Every RPC the server serves. Read: looks, or acts with a trained policy (Act and GetAttention
// keep a session's recurrent state, CloseSession frees it); admin: creates, changes or deletes
// runs, checkpoints or environments, or spends the server's time on evaluation episodes.
constexpr MethodRole kMethodRoles[] = {
    {"/cadp.v1.EnvironmentService/ListScenarios", Role::kRead},
    {"/cadp.v1.EnvironmentService/CreateEnvironments", Role::kAdmin},
    {"/cadp.v1.EnvironmentService/ResetEnvironments", Role::kAdmin},
    {"/cadp.v1.EnvironmentService/StepEnvironments", Role::kAdmin},
    {"/cadp.v1.EnvironmentService/GetFrames", Role::kRead},
    {"/cadp.v1.EnvironmentService/GetEnvironmentStats", Role::kRead},
    {"/cadp.v1.EnvironmentService/ListEnvironments", Role::kRead},
    {"/cadp.v1.EnvironmentService/CloseEnvironments", Role::kAdmin},
    {"/cadp.v1.EnvironmentService/HostEnvironments", Role::kAdmin},
    {"/cadp.v1.PolicyService/Act", Role::kRead},
    {"/cadp.v1.PolicyService/GetAttention", Role::kRead},
    {"/cadp.v1.PolicyService/CloseSession", Role::kRead},
    {"/cadp.v1.PolicyService/ExportPolicy", Role::kRead},
    {"/cadp.v1.TrainingService/ListPresets", Role::kRead},
    {"/cadp.v1.TrainingService/CreateRun", Role::kAdmin},
    {"/cadp.v1.TrainingService/GetRun", Role::kRead},
    {"/cadp.v1.TrainingService/ListRuns", Role::kRead},
    {"/cadp.v1.TrainingService/StartRun", Role::kAdmin},
    {"/cadp.v1.TrainingService/PauseRun", Role::kAdmin},
    {"/cadp.v1.TrainingService/ResumeRun", Role::kAdmin},
    {"/cadp.v1.TrainingService/StopRun", Role::kAdmin},
    {"/cadp.v1.TrainingService/SetPhase", Role::kAdmin},
    {"/cadp.v1.TrainingService/WatchRun", Role::kRead},
    {"/cadp.v1.TrainingService/Evaluate", Role::kAdmin},
    {"/cadp.v1.TrainingService/GetMetrics", Role::kRead},
    {"/cadp.v1.TrainingService/SaveCheckpoint", Role::kAdmin},
    {"/cadp.v1.TrainingService/RestoreRun", Role::kAdmin},
    {"/cadp.v1.TrainingService/DeleteRun", Role::kAdmin},
    {"/grpc.health.v1.Health/Check", Role::kOpen},
    {"/grpc.health.v1.Health/Watch", Role::kOpen},
    // The server serves v1alpha; v1 is listed so that a read client asking for it first (buf
    // curl does) gets UNIMPLEMENTED and falls back, instead of PERMISSION_DENIED.
    {"/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", Role::kRead},
    {"/grpc.reflection.v1.ServerReflection/ServerReflectionInfo", Role::kRead},
};

// Whether `given` equals `known`, in time that depends on the lengths only (no early exit).
bool ConstantTimeEquals(absl::string_view known, absl::string_view given) {
  if (given.empty()) return false;
  unsigned char diff = known.size() == given.size() ? 0 : 1;
  for (size_t i = 0; i < known.size(); ++i) {
    diff |= static_cast<unsigned char>(known[i] ^ given[i % given.size()]);
  }
  return diff == 0;
}

}  // namespace

absl::string_view RoleName(Role role) {
  switch (role) {
    case Role::kOpen:
      return "open";
    case Role::kRead:
      return "read";
    case Role::kAdmin:
      return "admin";
  }
  return "admin";
}

absl::Span<const MethodRole> MethodRoles() { return kMethodRoles; }

Role RequiredRole(absl::string_view method) {
  for (const MethodRole& row : kMethodRoles) {
    if (row.method == method) return row.role;
  }
  return Role::kAdmin;
}

absl::StatusOr<TokenTable> TokenTable::Parse(absl::string_view text) {
  TokenTable table;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line.substr(0, line.find('#')));
    if (line.empty()) continue;
    std::vector<absl::string_view> fields =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    const std::string where = absl::StrCat("token file line ", line_number, ": ");
    if (fields.size() != 2) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "expected '<role> <token>' (roles: admin, read)"));
    }
    Role role;
    if (fields[0] == "admin") {
      role = Role::kAdmin;
    } else if (fields[0] == "read") {
      role = Role::kRead;
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "unknown role '", fields[0], "' (roles: admin, read)"));
    }
    if (fields[1].size() < kMinTokenLength) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "the token is shorter than ", kMinTokenLength,
                       " characters (make one with `openssl rand -hex 32`)"));
    }
    if (table.Find(fields[1]).has_value()) {
      return absl::InvalidArgumentError(absl::StrCat(where, "the token is listed twice"));
    }
    table.entries_.emplace_back(std::string(fields[1]), role);
  }
  if (table.entries_.empty()) {
    return absl::InvalidArgumentError(
        "the token file lists no token (one '<role> <token>' per line, roles admin and read)");
  }
  return table;
}

absl::StatusOr<TokenTable> TokenTable::ReadFile(const std::string& path) {
  absl::StatusOr<std::string> text = ReadSecurityFile("--auth_token_file", path);
  if (!text.ok()) return text.status();
  absl::StatusOr<TokenTable> table = Parse(*text);
  if (!table.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", table.status().message()));
  }
  return table;
}

std::optional<Role> TokenTable::Find(absl::string_view token) const {
  std::optional<Role> found;
  for (const auto& [known, role] : entries_) {
    if (ConstantTimeEquals(known, token)) found = role;
  }
  return found;
}

grpc::Status Authorize(const TokenTable& tokens, absl::string_view method,
                       absl::string_view authorization) {
  const Role needed = RequiredRole(method);
  if (needed == Role::kOpen) return grpc::Status::OK;
  constexpr absl::string_view kScheme = "Bearer ";
  if (authorization.empty()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        "this server needs a token: send 'authorization: Bearer <token>' "
                        "metadata (cadpctl --token, Client(token=...), or CADP_TOKEN)");
  }
  if (authorization.size() <= kScheme.size() ||
      !absl::StartsWithIgnoreCase(authorization, kScheme)) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        "the authorization metadata is not 'Bearer <token>'");
  }
  const std::optional<Role> role = tokens.Find(authorization.substr(kScheme.size()));
  if (!role.has_value()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "unknown token");
  }
  if (*role < needed) {
    return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                        absl::StrCat(method.substr(method.find_first_not_of('/')), " needs the ",
                                     RoleName(needed), " role; this token has ", RoleName(*role)));
  }
  return grpc::Status::OK;
}

absl::StatusOr<std::string> ReadSecurityFile(absl::string_view flag, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  if (in) text << in.rdbuf();
  if (!in || in.bad()) {
    return absl::NotFoundError(absl::StrCat(flag, ": cannot read ", path));
  }
  return text.str();
}

}  // namespace cadp
