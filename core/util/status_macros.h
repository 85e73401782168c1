// Status propagation macros for absl::Status / absl::StatusOr.
//
// Debian's Abseil 20220623 ships no status macros, so the project carries these two. They are
// used everywhere inside core/ and server/; nothing else is needed to propagate errors.
//
// Example:
//   absl::StatusOr<int> ParsePort(std::string_view s);
//   absl::Status Listen(std::string_view s) {
//     ASSIGN_OR_RETURN(int port, ParsePort(s));
//     RETURN_IF_ERROR(Bind(port));
//     return absl::OkStatus();
//   }
#ifndef CADP_CORE_UTIL_STATUS_MACROS_H_
#define CADP_CORE_UTIL_STATUS_MACROS_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"

// RETURN_IF_ERROR(expr): evaluates expr (an absl::Status or absl::StatusOr) once and returns its
// status from the enclosing function when it is not OK.
#define RETURN_IF_ERROR(expr)                                                            \
  do {                                                                                   \
    if (auto cadp_status_ = ::cadp::util_internal::ToStatus(expr); !cadp_status_.ok()) { \
      return cadp_status_;                                                               \
    }                                                                                    \
  } while (false)

#define CADP_STATUS_CONCAT_INNER_(a, b) a##b
#define CADP_STATUS_CONCAT_(a, b) CADP_STATUS_CONCAT_INNER_(a, b)

// ASSIGN_OR_RETURN(lhs, expr): evaluates expr (an absl::StatusOr<T>); on error returns its status,
// otherwise moves the value into lhs, which may be a declaration (`auto x`) or an lvalue.
#define ASSIGN_OR_RETURN(lhs, expr) \
  CADP_ASSIGN_OR_RETURN_IMPL_(CADP_STATUS_CONCAT_(cadp_statusor_, __LINE__), lhs, expr)

#define CADP_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr)   \
  auto statusor = (expr);                                  \
  if (!statusor.ok()) return std::move(statusor).status(); \
  lhs = std::move(statusor).value()

namespace cadp::util_internal {
inline const absl::Status& ToStatus(const absl::Status& s) { return s; }
template <typename T>
inline absl::Status ToStatus(const absl::StatusOr<T>& s) {
  return s.status();
}
}  // namespace cadp::util_internal

#endif  // CADP_CORE_UTIL_STATUS_MACROS_H_
