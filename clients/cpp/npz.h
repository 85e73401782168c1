// NumPy .npy / .npz reading and writing for the policy files (docs/export.md, "File format").
//
// Writes what np.savez writes: an uncompressed (stored) zip whose members are "<name>.npy", each
// a .npy version 1.0 array in C order. Reads stored members of any np.savez file, including the
// zip64 records numpy writes; compressed members (np.savez_compressed) are UNIMPLEMENTED. The zip
// container is libzip's (docs/architecture.md, "Libraries we use and code we keep"); the .npy
// header is ours.
// Element types: float32 ("<f4"), float64 ("<f8", converted to float32 on reading), uint8
// ("|u1"), int64 ("<i8") and int32 ("<i4").
//
// Thread-safety: free functions on caller-owned values.
//
// Example:
//   std::vector<cadp::NpyArray> arrays = {cadp::NpyArray::Float("fc1.weight", {2, 3}, w)};
//   RETURN_IF_ERROR(cadp::WriteNpz("policy.npz", arrays));
//   ASSIGN_OR_RETURN(std::vector<cadp::NpyArray> back, cadp::ReadNpz("policy.npz"));
#ifndef CADP_CLIENTS_CPP_NPZ_H_
#define CADP_CLIENTS_CPP_NPZ_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace cadp {

// One named array; exactly one of `floats` / `bytes` / `ints` holds the elements (row-major).
struct NpyArray {
  enum class Type { kFloat32, kUint8, kInt64 };
  std::string name;  // the member name without ".npy"
  Type type = Type::kFloat32;
  std::vector<int64_t> shape;
  std::vector<float> floats;   // kFloat32 (and float64 files, converted)
  std::vector<uint8_t> bytes;  // kUint8
  std::vector<int64_t> ints;   // kInt64 (and int32 files, widened)

  static NpyArray Float(std::string name, std::vector<int64_t> shape, std::vector<float> values);
  static NpyArray Bytes(std::string name, std::vector<uint8_t> values);  // 1-D
  int64_t size() const;                                                  // product of the shape
};

// Serializes one array as a .npy file's bytes.
std::string EncodeNpy(const NpyArray& array);
// Parses a .npy file's bytes (INVALID_ARGUMENT on a malformed header, an unsupported dtype,
// Fortran order, or a payload shorter than the shape).
absl::StatusOr<NpyArray> DecodeNpy(const std::string& bytes, const std::string& name);

// Writes `arrays` (at least one, with distinct names) as an np.savez archive at `path` (written to
// a temporary file beside it, then renamed).
absl::Status WriteNpz(const std::string& path, const std::vector<NpyArray>& arrays);
// Reads every member of an .npz archive, in archive order. NOT_FOUND for a missing file,
// INVALID_ARGUMENT for one that is not a zip of .npy arrays, DATA_LOSS on a CRC mismatch.
absl::StatusOr<std::vector<NpyArray>> ReadNpz(const std::string& path);
// The same from an archive's bytes in memory; `origin` names it in the errors.
absl::StatusOr<std::vector<NpyArray>> ParseNpz(absl::string_view bytes, const std::string& origin);

}  // namespace cadp

#endif  // CADP_CLIENTS_CPP_NPZ_H_
