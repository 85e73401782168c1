// Policy files: an exported decentralized policy on disk (docs/export.md, "File format").
//
// An np.savez archive with one float32 array per tensor under its PyTorch state_dict name and
// "__layout__", a uint8 array holding the UTF-8 JSON object of the PolicyInputLayout fields by
// their proto names plus "t_env". The Python client (cadp_client) writes and reads the same file.
//
// Thread-safety: free functions on caller-owned values.
//
// Example:
//   ASSIGN_OR_RETURN(cadp::ExportedPolicy policy, client.ExportPolicy(run_id));
//   RETURN_IF_ERROR(cadp::WritePolicyFile("policy.npz", policy));
//   ASSIGN_OR_RETURN(policy, cadp::ReadPolicyFile("policy.npz"));
#ifndef CADP_CLIENTS_CPP_POLICY_FILE_H_
#define CADP_CLIENTS_CPP_POLICY_FILE_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "clients/cpp/client.h"

namespace cadp {

// The archive member that holds the layout JSON.
inline constexpr char kPolicyLayoutMember[] = "__layout__";

// Writes `policy` to `path` (replaced atomically).
absl::Status WritePolicyFile(const std::string& path, const ExportedPolicy& policy);
// Reads a policy file: tensors in archive order, the layout and t_env. INVALID_ARGUMENT when the
// file has no "__layout__" or its JSON lacks a field (the message names it).
absl::StatusOr<ExportedPolicy> ReadPolicyFile(const std::string& path);
// The same from a file's bytes in memory; `origin` names it in the errors.
absl::StatusOr<ExportedPolicy> ParsePolicyFile(absl::string_view bytes, const std::string& origin);

// The layout as the file's JSON object (compact, one line).
std::string LayoutJson(const v1::PolicyInputLayout& layout, int64_t t_env);

}  // namespace cadp

#endif  // CADP_CLIENTS_CPP_POLICY_FILE_H_
