#include "core/util/file_io.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/util/file_size_limit.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {
namespace fs = std::filesystem;

std::string Read(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

fs::path FreshDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(FileIoTest, WriteFileAtomicallyReplacesTheFile) {
  const fs::path dir = FreshDir("file_io_write");
  const std::string path = (dir / "status.json").string();
  ASSERT_TRUE(WriteFileAtomically(path, "old\n", /*sync=*/false).ok());
  ASSERT_TRUE(WriteFileAtomically(path, "new\n", /*sync=*/true).ok());
  EXPECT_EQ(Read(path), "new\n");
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  fs::remove_all(dir);
}

// The bug the disk-full trial found (bench/crash_trials.py): the writer checked its stream
// before the buffered bytes were written, and on a full disk renamed an empty temporary file over
// status.json, which Run::Open cannot parse: a restart then would have skipped the run.
TEST(FileIoTest, AFullDiskLeavesTheOldFileAndNoTemporaryFile) {
  const fs::path dir = FreshDir("file_io_full");
  const std::string path = (dir / "status.json").string();
  ASSERT_TRUE(WriteFileAtomically(path, "old\n", /*sync=*/false).ok());
  absl::Status st;
  {
    ScopedFileSizeLimit limit(100);
    st = WriteFileAtomically(path, std::string(1000, 'x'), /*sync=*/false);
  }
  EXPECT_FALSE(st.ok());
  EXPECT_TRUE(IsStorageError(st)) << st;
  EXPECT_NE(st.message().find(path + ".tmp"), std::string::npos) << st;
  EXPECT_EQ(Read(path), "old\n");
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  fs::remove_all(dir);
}

TEST(FileIoTest, AFailedAppendIsCutBackOff) {
  const fs::path dir = FreshDir("file_io_append");
  const std::string path = (dir / "metrics.jsonl").string();
  ASSERT_TRUE(AppendToFile(path, "{\"t_env\": 1}\n").ok());
  absl::Status st;
  {
    ScopedFileSizeLimit limit(40);  // room for part of the next line only
    st = AppendToFile(path, "{\"t_env\": 2, \"padding\": \"xxxxxxxxxxxxxxxxxxxxxxxx\"}\n");
  }
  EXPECT_TRUE(IsStorageError(st)) << st;
  EXPECT_EQ(Read(path), "{\"t_env\": 1}\n");
  ASSERT_TRUE(AppendToFile(path, "{\"t_env\": 3}\n").ok());
  EXPECT_EQ(Read(path), "{\"t_env\": 1}\n{\"t_env\": 3}\n");
  fs::remove_all(dir);
}

TEST(FileIoTest, ENOSPCIsResourceExhausted) {
  // /dev/full answers every write with ENOSPC; appending to it is the simplest full disk.
  const absl::Status st = AppendToFile("/dev/full", "x");
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.code(), absl::StatusCode::kResourceExhausted) << st;
  EXPECT_TRUE(IsStorageError(st));
  EXPECT_FALSE(IsStorageError(absl::ResourceExhaustedError("out of memory")));
}

TEST(FileIoTest, RemoveStaleTemporaryFilesRemovesOnlyThem) {
  const fs::path dir = FreshDir("file_io_stale");
  std::ofstream(dir / "400.ckpt.tmp") << "partial";
  std::ofstream(dir / "status.json.tmp") << "{";
  std::ofstream(dir / "400.ckpt") << "whole";
  EXPECT_EQ(RemoveStaleTemporaryFiles(dir.string()), 2);
  EXPECT_TRUE(fs::exists(dir / "400.ckpt"));
  EXPECT_FALSE(fs::exists(dir / "400.ckpt.tmp"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cadp
