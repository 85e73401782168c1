#include "core/util/logging.h"

#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <string>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace cadp {
namespace {
std::atomic<int> g_level{static_cast<int>(LogSeverity::kInfo)};
constexpr char kSeverityLetters[] = "DIWEF";
}  // namespace

void SetLogLevel(LogSeverity level) { g_level.store(static_cast<int>(level)); }
LogSeverity GetLogLevel() { return static_cast<LogSeverity>(g_level.load()); }

absl::StatusOr<LogSeverity> ParseLogSeverity(absl::string_view name) {
  const std::string n = absl::AsciiStrToLower(name);
  if (n == "debug") return LogSeverity::kDebug;
  if (n == "info") return LogSeverity::kInfo;
  if (n == "warning") return LogSeverity::kWarning;
  if (n == "error") return LogSeverity::kError;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown log level '", name, "'; accepted: debug, info, warning, error"));
}

namespace logging_internal {

LogMessage::LogMessage(LogSeverity severity, const char* file, int line) : severity_(severity) {
  absl::string_view path(file);
  if (auto slash = path.rfind('/'); slash != absl::string_view::npos) path.remove_prefix(slash + 1);
  stream_ << kSeverityLetters[static_cast<int>(severity)]
          << absl::FormatTime("%m%d %H:%M:%E6S", absl::Now(), absl::LocalTimeZone()) << ' ' << path
          << ':' << line << "] ";
}

LogMessage::~LogMessage() {
  std::string text = stream_.str();
  text.push_back('\n');
  // One write per line so lines of concurrent threads do not interleave.
  ssize_t ignored = ::write(STDERR_FILENO, text.data(), text.size());
  (void)ignored;
  if (severity_ == LogSeverity::kFatal) std::abort();
}

}  // namespace logging_internal
}  // namespace cadp
