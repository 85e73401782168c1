// File writes that a crash or a full disk cannot tear: a whole file replaced through a temporary
// file and a rename, and appends to a line-per-record log that land whole or not at all.
//
// Errors carry errno's canonical code (absl::ErrnoToStatus: ENOSPC and EDQUOT are
// RESOURCE_EXHAUSTED) and a mark that IsStorageError() reads, so a caller can tell "the disk
// refused" from its own errors with the same code (a run pauses on the first, fails on the
// second). On an error nothing is left behind: the target keeps its old contents and no temporary
// file remains.
//
// Thread-safety: the functions are thread-safe; two writers of one path at once are the caller's
// to prevent (WriteFileAtomically's temporary name is the path's + ".tmp").
//
// Example:
//   RETURN_IF_ERROR(WriteFileAtomically(dir + "/status.json", text, /*sync=*/false));
//   if (absl::Status st = AppendToFile(dir + "/metrics.jsonl", line); IsStorageError(st)) ...
#ifndef CADP_CORE_UTIL_FILE_IO_H_
#define CADP_CORE_UTIL_FILE_IO_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace cadp {

// Writes `bytes` to `path` + ".tmp", then renames it over `path`: a reader, or a process started
// after a crash at any moment, finds the old file or the new one, never a part. With `sync` the
// file is fsynced before the rename (a checkpoint's durability beyond a power cut).
absl::Status WriteFileAtomically(const std::string& path, absl::string_view bytes, bool sync);

// Appends `bytes` to `path` (created if absent). A write that fails part-way (a full disk) is cut
// back to the file's previous size, so a log of whole lines stays a log of whole lines. A crash
// in the middle of the write can still leave a torn last line, which readers skip.
absl::Status AppendToFile(const std::string& path, absl::string_view bytes);

// `status` came from one of the functions above failing on the file system.
bool IsStorageError(const absl::Status& status);

// The `.tmp` files a crash left beside the files written by WriteFileAtomically in `dir` (not
// recursive), removed; returns how many. Call it only while nothing writes in `dir`.
int RemoveStaleTemporaryFiles(const std::string& dir);

}  // namespace cadp

#endif  // CADP_CORE_UTIL_FILE_IO_H_
