#include "core/util/file_io.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <filesystem>

#include "absl/strings/cord.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace cadp {
namespace {

constexpr char kStoragePayload[] = "type.cadp/storage_error";

absl::Status StorageError(int error_number, const std::string& what) {
  absl::Status st = absl::ErrnoToStatus(error_number, what);
  st.SetPayload(kStoragePayload, absl::Cord(what));
  return st;
}

// Writes all of `bytes` to `fd`; 0 or the errno of the failed write.
int WriteAll(int fd, absl::string_view bytes) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    done += static_cast<size_t>(n);
  }
  return 0;
}

}  // namespace

absl::Status WriteFileAtomically(const std::string& path, absl::string_view bytes, bool sync) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return StorageError(errno, absl::StrCat("cannot create ", tmp));
  int err = WriteAll(fd, bytes);
  std::string what = absl::StrCat("cannot write ", tmp);
  if (err == 0 && sync && ::fsync(fd) != 0) {
    err = errno;
    what = absl::StrCat("cannot fsync ", tmp);
  }
  if (::close(fd) != 0 && err == 0) {  // a deferred write error (NFS, quotas) shows here
    err = errno;
    what = absl::StrCat("cannot close ", tmp);
  }
  if (err == 0 && std::rename(tmp.c_str(), path.c_str()) != 0) {
    err = errno;
    what = absl::StrCat("cannot rename ", tmp, " to ", path);
  }
  if (err != 0) {
    ::unlink(tmp.c_str());  // a partial file would hold the space a full disk lacks
    return StorageError(err, what);
  }
  return absl::OkStatus();
}

absl::Status AppendToFile(const std::string& path, absl::string_view bytes) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) return StorageError(errno, absl::StrCat("cannot open ", path));
  struct stat before;
  if (::fstat(fd, &before) != 0) {
    const int err = errno;
    ::close(fd);
    return StorageError(err, absl::StrCat("cannot stat ", path));
  }
  int err = WriteAll(fd, bytes);
  if (err != 0 && S_ISREG(before.st_mode)) {
    // Cut off what part of `bytes` made it (ftruncate frees space; it does not need any).
    if (::ftruncate(fd, before.st_size) != 0) {
      err = errno;
      ::close(fd);
      return StorageError(err, absl::StrCat("cannot cut a failed append back off ", path));
    }
  }
  if (::close(fd) != 0 && err == 0) err = errno;
  if (err != 0) return StorageError(err, absl::StrCat("cannot append to ", path));
  return absl::OkStatus();
}

bool IsStorageError(const absl::Status& status) {
  return !status.ok() && status.GetPayload(kStoragePayload).has_value();
}

int RemoveStaleTemporaryFiles(const std::string& dir) {
  int removed = 0;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.is_regular_file(ec) && absl::EndsWith(entry.path().filename().string(), ".tmp") &&
        std::filesystem::remove(entry.path(), ec)) {
      ++removed;
    }
  }
  return removed;
}

}  // namespace cadp
