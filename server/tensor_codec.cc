#include "server/tensor_codec.h"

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

absl::StatusOr<std::vector<float>> DecodeFloatTensor(const v1::Tensor& tensor,
                                                     absl::Span<const int64_t> expected_shape,
                                                     absl::string_view name) {
  if (tensor.dtype() != v1::DTYPE_FLOAT32) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": dtype must be DTYPE_FLOAT32, got ", v1::DType_Name(tensor.dtype())));
  }
  const auto shape_text = [](auto&& s) { return absl::StrCat("[", absl::StrJoin(s, ","), "]"); };
  bool shape_ok = tensor.shape_size() == static_cast<int>(expected_shape.size());
  int64_t count = 1;
  for (int i = 0; i < tensor.shape_size(); ++i) {
    if (tensor.shape(i) < 0) shape_ok = false;
    if (shape_ok && expected_shape[i] >= 0 && tensor.shape(i) != expected_shape[i]) {
      shape_ok = false;
    }
    count *= tensor.shape(i);
  }
  if (!shape_ok) {
    std::vector<std::string> expected;
    for (int64_t d : expected_shape) expected.push_back(d < 0 ? "*" : absl::StrCat(d));
    return absl::InvalidArgumentError(absl::StrCat(name, ": expected shape ", shape_text(expected),
                                                   ", got ", shape_text(tensor.shape())));
  }
  std::vector<float> out;
  if (tensor.has_float_values()) {
    if (tensor.float_values().values_size() != count) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": shape ", shape_text(tensor.shape()),
                                                     " needs ", count, " values, got ",
                                                     tensor.float_values().values_size()));
    }
    out.assign(tensor.float_values().values().begin(), tensor.float_values().values().end());
  } else {
    if (static_cast<int64_t>(tensor.data().size()) != count * 4) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": shape ", shape_text(tensor.shape()),
                                                     " needs ", count * 4, " bytes, got ",
                                                     tensor.data().size()));
    }
    out.resize(count);
    std::memcpy(out.data(), tensor.data().data(), tensor.data().size());
  }
  return out;
}

}  // namespace cadp
