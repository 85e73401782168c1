// Tokens and roles: who may call which RPC (issue 16).
//
// A token file (--auth_token_file) holds one `<role> <token>` per line; `#` starts a comment and
// blank lines are skipped. The roles: `admin` may call every RPC; `read` may call the ones that
// only look or act with a trained policy (list, get, watch, metrics, act, attention, export,
// reflection) but not those that create, start, stop, delete or restore runs, write checkpoints,
// or create, step or close environments. Health is open to everyone.
//
// MethodRoles() is the one table from each RPC's full method name ("/cadp.v1.TrainingService/
// CreateRun") to the role it needs. A method missing from it needs admin, so an RPC added to a
// proto without a row here is closed, not open; auth_test checks that every method of every
// service the server registers has a row.
//
// A call carries its token as `authorization: Bearer <token>` metadata. Authorize() answers
// UNAUTHENTICATED for a missing or unknown token and PERMISSION_DENIED for a read token on an
// admin RPC. Tokens are compared in constant time and never appear in a message or a log line.
//
// Thread-safety: a TokenTable is immutable once parsed; safe for concurrent use.
//
// Example:
//   ASSIGN_OR_RETURN(TokenTable tokens, TokenTable::ReadFile("/run/secrets/cadp_tokens"));
//   grpc::Status s = Authorize(tokens, "/cadp.v1.TrainingService/CreateRun", "Bearer 3f9c...");
#ifndef CADP_SERVER_AUTH_H_
#define CADP_SERVER_AUTH_H_

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "grpcpp/support/status.h"

namespace cadp {

// What a call needs, weakest first: kOpen (no token), kRead, kAdmin.
enum class Role { kOpen, kRead, kAdmin };

// "open", "read", "admin".
absl::string_view RoleName(Role role);

struct MethodRole {
  absl::string_view method;  // the full method name, as in the HTTP/2 :path
  Role role;
};

// The table: every RPC the server serves and the role it needs.
absl::Span<const MethodRole> MethodRoles();

// The role `method` needs: its row in MethodRoles(), kAdmin for a method without one.
Role RequiredRole(absl::string_view method);

// The tokens of a token file and their roles.
class TokenTable {
 public:
  // Parses a token file's text. INVALID_ARGUMENT naming the line (never its token) for a line
  // that is not `<role> <token>`, an unknown role, a token shorter than 16 characters, a token
  // listed twice, or a file without any token.
  static absl::StatusOr<TokenTable> Parse(absl::string_view text);
  // Reads and parses `path` (ReadSecurityFile's errors, else Parse's).
  static absl::StatusOr<TokenTable> ReadFile(const std::string& path);

  // The role of `token`, or nullopt when it is not in the table. Every entry is compared, each
  // in time that depends only on the lengths, so the time taken says nothing about which bytes
  // matched.
  std::optional<Role> Find(absl::string_view token) const;

  size_t size() const { return entries_.size(); }

 private:
  std::vector<std::pair<std::string, Role>> entries_;
};

// Whether a call of `method` with the `authorization` metadata value (empty when absent) may
// proceed: OK, UNAUTHENTICATED (no token, not `Bearer <token>`, or an unknown token) or
// PERMISSION_DENIED (the token's role is below the method's).
grpc::Status Authorize(const TokenTable& tokens, absl::string_view method,
                       absl::string_view authorization);

// The whole of a security file (a token file, a PEM certificate or key) that the flag `flag`
// names; NOT_FOUND naming the flag and the path when it cannot be read.
absl::StatusOr<std::string> ReadSecurityFile(absl::string_view flag, const std::string& path);

}  // namespace cadp

#endif  // CADP_SERVER_AUTH_H_
