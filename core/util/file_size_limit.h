// ScopedFileSizeLimit: for tests, a full disk without a mount. While it lives, this process may
// not make a regular file larger than `bytes` (RLIMIT_FSIZE): a write past it writes what fits and
// the next one fails with EFBIG, as a write to a full file system does with ENOSPC. SIGXFSZ, which
// the kernel sends with it, is ignored meanwhile. Restores both on destruction.
//
// Thread-safety: process-wide state; one at a time, in tests only.
//
// Example:
//   { ScopedFileSizeLimit limit(4096); EXPECT_FALSE(WriteFileAtomically(path, big, false).ok()); }
#ifndef CADP_CORE_UTIL_FILE_SIZE_LIMIT_H_
#define CADP_CORE_UTIL_FILE_SIZE_LIMIT_H_

#include <signal.h>
#include <sys/resource.h>

#include <cstdint>

namespace cadp {

class ScopedFileSizeLimit {
 public:
  explicit ScopedFileSizeLimit(int64_t bytes) {
    getrlimit(RLIMIT_FSIZE, &saved_);
    previous_handler_ = signal(SIGXFSZ, SIG_IGN);
    rlimit limit = saved_;
    limit.rlim_cur = static_cast<rlim_t>(bytes);
    setrlimit(RLIMIT_FSIZE, &limit);
  }
  ~ScopedFileSizeLimit() {
    setrlimit(RLIMIT_FSIZE, &saved_);
    signal(SIGXFSZ, previous_handler_);
  }
  ScopedFileSizeLimit(const ScopedFileSizeLimit&) = delete;
  ScopedFileSizeLimit& operator=(const ScopedFileSizeLimit&) = delete;

 private:
  rlimit saved_{};
  sighandler_t previous_handler_ = SIG_DFL;
};

}  // namespace cadp

#endif  // CADP_CORE_UTIL_FILE_SIZE_LIMIT_H_
