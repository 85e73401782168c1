// TensorArchive: named tensors and scalars in a versioned, checksummed binary format, for
// parameters, optimizer state and whatever else a checkpoint carries.
//
// Format (all integers little-endian):
//   magic "CADPTNSR" (8 bytes), uint32 version (= 1), uint64 entry count, then per entry:
//   uint32 name length, name bytes, uint8 dtype (1 = float32, 2 = float64, 3 = int64),
//   uint32 rank, int64 dims[rank], uint64 byte count, the row-major data;
//   and finally uint64 FNV-1a-64 of every byte before it.
// Parse() checks every length against the buffer before reading, so a truncated, corrupt or
// foreign file is an error (DATA_LOSS, or INVALID_ARGUMENT for a wrong magic/version), never a
// crash. Names are unique; Put* replaces an entry of the same name.
//
// Not thread-safe; an archive is a value.
//
// Example:
//   cadp::nn::TensorArchive archive;
//   cadp::nn::SaveParameters(agent_params, "agent", &archive);
//   adam.SaveState("adam", &archive);
//   RETURN_IF_ERROR(archive.WriteFile(path));
//   ASSIGN_OR_RETURN(auto loaded, cadp::nn::TensorArchive::ReadFile(path));
//   RETURN_IF_ERROR(cadp::nn::LoadParameters(loaded, "agent", agent_params));
#ifndef CADP_CORE_NN_SERIALIZE_H_
#define CADP_CORE_NN_SERIALIZE_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/nn/parameter.h"
#include "core/nn/tensor.h"
#include "core/util/rng.h"

namespace cadp::nn {

enum class DType : uint8_t { kFloat32 = 1, kFloat64 = 2, kInt64 = 3 };

class TensorArchive {
 public:
  struct Entry {
    DType dtype;
    std::vector<int64_t> shape;
    std::string data;  // row-major elements, little-endian
  };

  static constexpr uint32_t kVersion = 1;

  // Stores m (as float32 for float, float64 for double) under `name` with the given shape
  // (whose element count must equal m.size()).
  template <typename T>
  void PutMatrix(absl::string_view name, const std::vector<int64_t>& shape, const Matrix<T>& m);
  void PutInt(absl::string_view name, int64_t value);
  void PutDouble(absl::string_view name, double value);
  // A random generator's state as four integers "<name>.0" .. "<name>.3".
  void PutRngState(absl::string_view name, const Rng::State& state);

  // Reads `name` into *out, resized to [rows, cols]; the stored shape must equal `shape`
  // (NOT_FOUND if absent, INVALID_ARGUMENT on a shape or dtype mismatch). float32 and float64
  // convert into each other.
  template <typename T>
  absl::Status GetMatrix(absl::string_view name, const std::vector<int64_t>& shape, Index rows,
                         Index cols, Matrix<T>* out) const;
  absl::StatusOr<int64_t> GetInt(absl::string_view name) const;
  absl::StatusOr<double> GetDouble(absl::string_view name) const;
  absl::StatusOr<Rng::State> GetRngState(absl::string_view name) const;

  bool Contains(absl::string_view name) const;
  const std::map<std::string, Entry, std::less<>>& entries() const { return entries_; }

  std::string Serialize() const;
  static absl::StatusOr<TensorArchive> Parse(absl::string_view bytes);
  // The FNV-1a-64 checksum a serialized archive ends with, of the bytes before it.
  static uint64_t Checksum(absl::string_view bytes);

  // Writes to `path` through a temporary file in the same directory, fsynced and renamed, so a
  // crash leaves either the old file or the new one (core/util/file_io.h: a full disk is
  // RESOURCE_EXHAUSTED, leaves no temporary file, and IsStorageError says it was the disk).
  absl::Status WriteFile(const std::string& path) const;
  static absl::StatusOr<TensorArchive> ReadFile(const std::string& path);

 private:
  std::map<std::string, Entry, std::less<>> entries_;
};

// Stores every parameter's value as JoinName(prefix, name) with its PyTorch shape.
template <typename T>
void SaveParameters(const ParameterList<T>& params, absl::string_view prefix,
                    TensorArchive* archive);
// Loads every parameter from JoinName(prefix, name); all must be present with their shapes
// (nothing is changed when any is missing or mismatched).
template <typename T>
absl::Status LoadParameters(const TensorArchive& archive, absl::string_view prefix,
                            const ParameterList<T>& params);

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_SERIALIZE_H_
