// What every fuzz target shares: a property check that fails loudly (libFuzzer reports a crash,
// keeps the input as crash-<sha1> and stops; a violated property is a finding like a crash), and
// quiet logs (a warning per input, such as an old config field name, would flood the output and
// slow the run).
#ifndef CADP_FUZZ_CHECK_H_
#define CADP_FUZZ_CHECK_H_

#include <cstdio>
#include <cstdlib>

#include "core/util/logging.h"

namespace cadp::fuzz {
inline const bool kQuietLogs = (SetLogLevel(LogSeverity::kError), true);
}  // namespace cadp::fuzz

#define FUZZ_CHECK(condition, ...)                                               \
  do {                                                                           \
    if (!(condition)) {                                                          \
      std::fprintf(stderr, "%s:%d: property failed: %s: ", __FILE__, __LINE__, #condition); \
      std::fprintf(stderr, __VA_ARGS__);                                         \
      std::fputc('\n', stderr);                                                  \
      std::abort();                                                              \
    }                                                                            \
  } while (0)

#endif  // CADP_FUZZ_CHECK_H_
