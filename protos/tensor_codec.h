// Tensor <-> dense array conversion for the cadp.v1.Tensor message (row-major, little-endian
// bytes or readable values; design section 3). Part of the API library: the server and the C++
// client share it.
#ifndef CADP_PROTOS_TENSOR_CODEC_H_
#define CADP_PROTOS_TENSOR_CODEC_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "cadp/v1/tensor.pb.h"

namespace cadp {

// Writes `values` with `shape` into `out` in the requested encoding.
void EncodeTensor(absl::Span<const float> values, absl::Span<const int64_t> shape,
                  v1::TensorEncoding encoding, v1::Tensor* out);
void EncodeTensor(absl::Span<const uint8_t> values, absl::Span<const int64_t> shape,
                  v1::TensorEncoding encoding, v1::Tensor* out);

// Reads a FLOAT32 tensor whose shape must equal `expected_shape` (-1 matches any size in that
// dimension). INVALID_ARGUMENT names `name`, the expected and the actual shape or payload size.
absl::StatusOr<std::vector<float>> DecodeFloatTensor(const v1::Tensor& tensor,
                                                     absl::Span<const int64_t> expected_shape,
                                                     absl::string_view name);
// Reads a 0/1 mask given as UINT8 or INT32 (values must be 0 or 1), same shape rules.
absl::StatusOr<std::vector<uint8_t>> DecodeMaskTensor(const v1::Tensor& tensor,
                                                      absl::Span<const int64_t> expected_shape,
                                                      absl::string_view name);

}  // namespace cadp

#endif  // CADP_PROTOS_TENSOR_CODEC_H_
