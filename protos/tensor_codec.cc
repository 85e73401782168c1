#include "protos/tensor_codec.h"

#include <bit>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace cadp {

static_assert(std::endian::native == std::endian::little,
              "Tensor.data is little-endian; this build copies bytes as they are in memory");

namespace {

bool UseValues(v1::TensorEncoding encoding) { return encoding == v1::TENSOR_ENCODING_VALUES; }

void SetShape(absl::Span<const int64_t> shape, v1::Tensor* out) {
  out->mutable_shape()->Assign(shape.begin(), shape.end());
}

}  // namespace

void EncodeTensor(absl::Span<const float> values, absl::Span<const int64_t> shape,
                  v1::TensorEncoding encoding, v1::Tensor* out) {
  out->set_dtype(v1::DTYPE_FLOAT32);
  SetShape(shape, out);
  if (UseValues(encoding)) {
    out->mutable_float_values()->mutable_values()->Assign(values.begin(), values.end());
  } else {
    out->set_data(values.data(), values.size() * sizeof(float));
  }
}

void EncodeTensor(absl::Span<const uint8_t> values, absl::Span<const int64_t> shape,
                  v1::TensorEncoding encoding, v1::Tensor* out) {
  out->set_dtype(v1::DTYPE_UINT8);
  SetShape(shape, out);
  if (UseValues(encoding)) {
    out->mutable_int32_values()->mutable_values()->Assign(values.begin(), values.end());
  } else {
    out->set_data(values.data(), values.size());
  }
}

namespace {

std::string ShapeText(const google::protobuf::RepeatedField<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ","), "]");
}

// The element count of `tensor` if its shape matches `expected_shape` (-1 = any), else
// INVALID_ARGUMENT.
absl::StatusOr<int64_t> CheckShape(const v1::Tensor& tensor,
                                   absl::Span<const int64_t> expected_shape,
                                   absl::string_view name) {
  const auto shape_text = [](auto&& s) { return absl::StrCat("[", absl::StrJoin(s, ","), "]"); };
  bool shape_ok = tensor.shape_size() == static_cast<int>(expected_shape.size());
  // More elements than any message can carry (4 bytes each under the 2 GiB protobuf limit) is a
  // bad shape too; checking before multiplying keeps the count from overflowing.
  constexpr int64_t kMaxElements = int64_t{1} << 31;
  int64_t count = 1;
  for (int i = 0; i < tensor.shape_size(); ++i) {
    const int64_t d = tensor.shape(i);
    if (d < 0 || (d > 0 && count > kMaxElements / d)) {
      shape_ok = false;
      break;
    }
    if (shape_ok && expected_shape[i] >= 0 && d != expected_shape[i]) shape_ok = false;
    count *= d;
  }
  if (!shape_ok) {
    std::vector<std::string> expected;
    for (int64_t d : expected_shape) expected.push_back(d < 0 ? "*" : absl::StrCat(d));
    return absl::InvalidArgumentError(absl::StrCat(name, ": expected shape ", shape_text(expected),
                                                   ", got ", ShapeText(tensor.shape())));
  }
  return count;
}

}  // namespace

absl::StatusOr<std::vector<float>> DecodeFloatTensor(const v1::Tensor& tensor,
                                                     absl::Span<const int64_t> expected_shape,
                                                     absl::string_view name) {
  if (tensor.dtype() != v1::DTYPE_FLOAT32) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": dtype must be DTYPE_FLOAT32, got ", v1::DType_Name(tensor.dtype())));
  }
  absl::StatusOr<int64_t> counted = CheckShape(tensor, expected_shape, name);
  if (!counted.ok()) return counted.status();
  const int64_t count = *counted;
  std::vector<float> out;
  if (tensor.has_float_values()) {
    if (tensor.float_values().values_size() != count) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": shape ", ShapeText(tensor.shape()),
                                                     " needs ", count, " values, got ",
                                                     tensor.float_values().values_size()));
    }
    out.assign(tensor.float_values().values().begin(), tensor.float_values().values().end());
  } else {
    if (static_cast<int64_t>(tensor.data().size()) != count * 4) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": shape ", ShapeText(tensor.shape()),
                                                     " needs ", count * 4, " bytes, got ",
                                                     tensor.data().size()));
    }
    out.resize(count);
    if (count > 0) std::memcpy(out.data(), tensor.data().data(), tensor.data().size());
  }
  return out;
}

}  // namespace cadp

namespace cadp {

absl::StatusOr<std::vector<uint8_t>> DecodeMaskTensor(const v1::Tensor& tensor,
                                                      absl::Span<const int64_t> expected_shape,
                                                      absl::string_view name) {
  if (tensor.dtype() != v1::DTYPE_UINT8 && tensor.dtype() != v1::DTYPE_INT32) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, ": dtype must be DTYPE_UINT8 or DTYPE_INT32, got ", v1::DType_Name(tensor.dtype())));
  }
  absl::StatusOr<int64_t> counted = CheckShape(tensor, expected_shape, name);
  if (!counted.ok()) return counted.status();
  const int64_t count = *counted;
  // The payload's size is checked before anything is allocated: a shape may claim 2^31
  // elements that the message does not hold.
  std::vector<uint8_t> out;
  if (tensor.has_int32_values()) {
    if (tensor.int32_values().values_size() != count) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": shape ", ShapeText(tensor.shape()),
                                                     " needs ", count, " values, got ",
                                                     tensor.int32_values().values_size()));
    }
    out.resize(count);
    for (int64_t i = 0; i < count; ++i) {
      const int32_t v = tensor.int32_values().values(i);
      if (v != 0 && v != 1) {
        return absl::InvalidArgumentError(
            absl::StrCat(name, ": mask values must be 0 or 1, got ", v));
      }
      out[i] = static_cast<uint8_t>(v);
    }
    return out;
  }
  const int64_t width = tensor.dtype() == v1::DTYPE_UINT8 ? 1 : 4;
  if (static_cast<int64_t>(tensor.data().size()) != count * width) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": shape ", ShapeText(tensor.shape()),
                                                   " needs ", count * width, " bytes, got ",
                                                   tensor.data().size()));
  }
  out.resize(count);
  for (int64_t i = 0; i < count; ++i) {
    int32_t v = 0;
    std::memcpy(&v, tensor.data().data() + i * width, width);
    if (v != 0 && v != 1) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": mask values must be 0 or 1, got ", v));
    }
    out[i] = static_cast<uint8_t>(v);
  }
  return out;
}

}  // namespace cadp
