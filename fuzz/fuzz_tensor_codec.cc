// Fuzzes the cadp.v1.Tensor decoders (protos/tensor_codec.h), which read every tensor a client
// sends (observations, avail_actions), on arbitrary wire bytes. Input: one byte that turns
// dimensions of the expected shape into wildcards (bit k: dimension k is -1; bit 7: the first
// dimension is expected one larger than sent, a mismatch), then a serialized Tensor.
// Properties: a decoder answers OK or INVALID_ARGUMENT, never allocates for elements the payload
// does not hold, and what it decodes re-encodes, in both encodings, to the same values.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "cadp/v1/tensor.pb.h"
#include "fuzz/check.h"
#include "protos/tensor_codec.h"

namespace {

using cadp::v1::Tensor;

std::vector<int64_t> ExpectedShape(const Tensor& tensor, uint8_t wildcards) {
  std::vector<int64_t> shape(tensor.shape().begin(), tensor.shape().end());
  for (size_t k = 0; k < shape.size() && k < 7; ++k) {
    if (wildcards >> k & 1) shape[k] = -1;
  }
  if ((wildcards & 0x80) && !shape.empty() && shape[0] >= 0) shape[0] += 1;
  return shape;
}

template <typename T>
void CheckRoundTrip(const std::vector<T>& values, const Tensor& tensor,
                    const std::vector<int64_t>& expected) {
  const std::vector<int64_t> shape(tensor.shape().begin(), tensor.shape().end());
  for (auto encoding : {cadp::v1::TENSOR_ENCODING_BYTES, cadp::v1::TENSOR_ENCODING_VALUES}) {
    Tensor again;
    cadp::EncodeTensor(absl::MakeConstSpan(values), shape, encoding, &again);
    std::vector<T> back;
    if constexpr (std::is_same_v<T, float>) {
      auto decoded = cadp::DecodeFloatTensor(again, expected, "again");
      FUZZ_CHECK(decoded.ok(), "%s", std::string(decoded.status().message()).c_str());
      back = *std::move(decoded);
    } else {
      auto decoded = cadp::DecodeMaskTensor(again, expected, "again");
      FUZZ_CHECK(decoded.ok(), "%s", std::string(decoded.status().message()).c_str());
      back = *std::move(decoded);
    }
    // Bitwise: NaN payloads must survive too.
    FUZZ_CHECK(back.size() == values.size() &&
                   (values.empty() ||
                    std::memcmp(back.data(), values.data(), values.size() * sizeof(T)) == 0),
               "encoding %d changed the values", static_cast<int>(encoding));
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  Tensor tensor;
  if (!tensor.ParseFromArray(data + 1, static_cast<int>(size - 1))) return 0;
  const std::vector<int64_t> expected = ExpectedShape(tensor, data[0]);

  auto floats = cadp::DecodeFloatTensor(tensor, expected, "observations");
  FUZZ_CHECK(floats.ok() || floats.status().code() == absl::StatusCode::kInvalidArgument, "%s",
             floats.status().ToString().c_str());
  if (floats.ok()) CheckRoundTrip(*floats, tensor, expected);

  auto mask = cadp::DecodeMaskTensor(tensor, expected, "avail_actions");
  FUZZ_CHECK(mask.ok() || mask.status().code() == absl::StatusCode::kInvalidArgument, "%s",
             mask.status().ToString().c_str());
  if (mask.ok()) {
    for (uint8_t v : *mask) FUZZ_CHECK(v <= 1, "mask value %d", v);
    CheckRoundTrip(*mask, tensor, expected);
  }
  return 0;
}
