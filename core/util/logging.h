// A small logging shim: Debian's Abseil 20220623 has no absl/log.
//
// CADP_LOG(INFO) << "listening on " << address;
// Lines go to stderr as "I1213 16:30:00.123456 server.cc:42] message", LevelDB/glog style.
// Thread-safe: each line is formatted in the caller's thread and written with one write.
// SetLogLevel() filters by severity; CADP_CHECK aborts with a message on a broken invariant.
#ifndef CADP_CORE_UTIL_LOGGING_H_
#define CADP_CORE_UTIL_LOGGING_H_

#include <sstream>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace cadp {

enum class LogSeverity { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3, kFatal = 4 };

// Messages below `level` are dropped. Default kInfo.
void SetLogLevel(LogSeverity level);
LogSeverity GetLogLevel();
// Parses "debug", "info", "warning", "error" (case-insensitive).
absl::StatusOr<LogSeverity> ParseLogSeverity(absl::string_view name);

namespace logging_internal {

class LogMessage {
 public:
  LogMessage(LogSeverity severity, const char* file, int line);
  ~LogMessage();  // Writes the line; aborts for kFatal.
  LogMessage(const LogMessage&) = delete;
  LogMessage& operator=(const LogMessage&) = delete;
  std::ostream& stream() { return stream_; }

 private:
  LogSeverity severity_;
  std::ostringstream stream_;
};

// Swallows the stream when a message is filtered out.
struct Voidify {
  void operator&(std::ostream&) {}
};

}  // namespace logging_internal
}  // namespace cadp

#define CADP_LOG_SEVERITY_DEBUG ::cadp::LogSeverity::kDebug
#define CADP_LOG_SEVERITY_INFO ::cadp::LogSeverity::kInfo
#define CADP_LOG_SEVERITY_WARNING ::cadp::LogSeverity::kWarning
#define CADP_LOG_SEVERITY_ERROR ::cadp::LogSeverity::kError
#define CADP_LOG_SEVERITY_FATAL ::cadp::LogSeverity::kFatal

#define CADP_LOG(severity)                                                                         \
  (CADP_LOG_SEVERITY_##severity < ::cadp::GetLogLevel())                                           \
      ? (void)0                                                                                    \
      : ::cadp::logging_internal::Voidify() &                                                      \
            ::cadp::logging_internal::LogMessage(CADP_LOG_SEVERITY_##severity, __FILE__, __LINE__) \
                .stream()

#define CADP_CHECK(condition)                                                                     \
  (condition)                                                                                     \
      ? (void)0                                                                                   \
      : ::cadp::logging_internal::Voidify() &                                                     \
            ::cadp::logging_internal::LogMessage(::cadp::LogSeverity::kFatal, __FILE__, __LINE__) \
                    .stream()                                                                     \
                << "Check failed: " #condition " "

#endif  // CADP_CORE_UTIL_LOGGING_H_
