// Fuzzes TensorArchive::Parse (core/nn/serialize.h), the reader of every checkpoint. Input: one
// mode byte, then the archive. Mode bit 0 set: the target appends the FNV-1a checksum itself, so
// mutations get past it into the entries; clear: the bytes are parsed as they are (a torn or
// foreign file).
// Properties: Parse answers OK, DATA_LOSS or INVALID_ARGUMENT; a parsed archive serializes and
// parses back to the same entries; typed reads of every entry answer OK or a documented error.
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/nn/serialize.h"
#include "fuzz/check.h"

namespace {

using cadp::nn::TensorArchive;

bool SameEntries(const TensorArchive& a, const TensorArchive& b) {
  if (a.entries().size() != b.entries().size()) return false;
  auto i = a.entries().begin();
  for (auto j = b.entries().begin(); j != b.entries().end(); ++i, ++j) {
    if (i->first != j->first || i->second.dtype != j->second.dtype ||
        i->second.shape != j->second.shape || i->second.data != j->second.data) {
      return false;
    }
  }
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  if (data[0] & 1) {
    const uint64_t checksum = cadp::nn::TensorArchive::Checksum(bytes);
    bytes.append(reinterpret_cast<const char*>(&checksum), sizeof(checksum));
  }
  auto archive = TensorArchive::Parse(bytes);
  FUZZ_CHECK(archive.ok() || archive.status().code() == absl::StatusCode::kDataLoss ||
                 archive.status().code() == absl::StatusCode::kInvalidArgument,
             "%s", archive.status().ToString().c_str());
  if (!archive.ok()) return 0;
  auto again = TensorArchive::Parse(archive->Serialize());
  FUZZ_CHECK(again.ok(), "%s", again.status().ToString().c_str());
  FUZZ_CHECK(SameEntries(*archive, *again), "Serialize/Parse changed the entries");
  for (const auto& [name, entry] : archive->entries()) {
    // Typed reads as a checkpoint's loader makes them, with the stored shape (as a matrix of
    // its first dimension by the rest) and as scalars. Parse bounds the element count, not the
    // dimensions of an empty entry, so the matrix read skips shapes whose dimensions overflow.
    int64_t rows = entry.shape.empty() ? 1 : entry.shape[0], cols = 1;
    bool fits = rows <= (int64_t{1} << 40);
    for (size_t k = 1; k < entry.shape.size() && fits; ++k) {
      fits = !__builtin_mul_overflow(cols, entry.shape[k], &cols) && cols <= (int64_t{1} << 40);
    }
    if (fits) {
      cadp::nn::Matrix<double> m;
      absl::Status read = archive->GetMatrix(name, entry.shape, rows, cols, &m);
      FUZZ_CHECK(read.ok() || read.code() == absl::StatusCode::kInvalidArgument, "%s",
                 read.ToString().c_str());
      if (read.ok()) FUZZ_CHECK(m.rows() == rows && m.cols() == cols, "GetMatrix's size");
    }
    auto i = archive->GetInt(name);
    FUZZ_CHECK(i.ok() || i.status().code() == absl::StatusCode::kInvalidArgument, "%s",
               i.status().ToString().c_str());
    auto d = archive->GetDouble(name);
    FUZZ_CHECK(d.ok() || d.status().code() == absl::StatusCode::kInvalidArgument, "%s",
               d.status().ToString().c_str());
  }
  return 0;
}
