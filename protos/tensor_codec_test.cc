#include "protos/tensor_codec.h"

#include <vector>

#include "gtest/gtest.h"

namespace cadp {
namespace {

TEST(TensorCodecTest, RoundTripsBothEncodings) {
  const std::vector<float> values = {1.5f, -2.0f, 3.25f, 0.0f, 7.0f, -8.5f};
  for (auto encoding : {v1::TENSOR_ENCODING_BYTES, v1::TENSOR_ENCODING_VALUES}) {
    v1::Tensor t;
    EncodeTensor(absl::MakeConstSpan(values), {2, 3}, encoding, &t);
    EXPECT_EQ(t.dtype(), v1::DTYPE_FLOAT32);
    EXPECT_EQ(t.has_float_values(), encoding == v1::TENSOR_ENCODING_VALUES);
    auto decoded = DecodeFloatTensor(t, {-1, 3}, "observations");
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(*decoded, values);
  }
}

TEST(TensorCodecTest, RejectsWrongShapeDtypeAndSize) {
  const std::vector<float> values = {1, 2, 3, 4};
  v1::Tensor t;
  EncodeTensor(absl::MakeConstSpan(values), {2, 2}, v1::TENSOR_ENCODING_BYTES, &t);
  auto wrong_shape = DecodeFloatTensor(t, {2, 3}, "observations");
  EXPECT_EQ(wrong_shape.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(wrong_shape.status().message(), "observations: expected shape [2,3], got [2,2]");
  t.set_data(std::string(12, '\0'));
  EXPECT_EQ(DecodeFloatTensor(t, {2, 2}, "x").status().code(), absl::StatusCode::kInvalidArgument);
  t.set_dtype(v1::DTYPE_INT32);
  EXPECT_EQ(DecodeFloatTensor(t, {2, 2}, "x").status().code(), absl::StatusCode::kInvalidArgument);
  v1::Tensor mask;
  const std::vector<uint8_t> bits = {1, 0, 1};
  EncodeTensor(absl::MakeConstSpan(bits), {3}, v1::TENSOR_ENCODING_VALUES, &mask);
  EXPECT_EQ(mask.dtype(), v1::DTYPE_UINT8);
  EXPECT_EQ(mask.int32_values().values(1), 0);
  EXPECT_EQ(*DecodeMaskTensor(mask, {3}, "mask"), bits);
  EncodeTensor(absl::MakeConstSpan(bits), {3}, v1::TENSOR_ENCODING_BYTES, &mask);
  EXPECT_EQ(*DecodeMaskTensor(mask, {-1}, "mask"), bits);
  mask.set_data(std::string("\x01\x02\x00", 3));
  EXPECT_EQ(DecodeMaskTensor(mask, {3}, "mask").status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Shapes whose element count would overflow (UBSan found the multiplication) are bad shapes, for a
// fixed and for a free dimension alike.
TEST(TensorCodecTest, RejectsShapesTooLargeToCount) {
  v1::Tensor t;
  t.set_dtype(v1::DTYPE_FLOAT32);
  for (int64_t d : {int64_t{1} << 31, int64_t{1} << 40}) t.add_shape(d);
  EXPECT_EQ(DecodeFloatTensor(t, {-1, -1}, "x").status().code(),
            absl::StatusCode::kInvalidArgument);
  v1::Tensor huge_batch;
  huge_batch.set_dtype(v1::DTYPE_FLOAT32);
  for (int64_t d : {int64_t{1} << 62, int64_t{3}, int64_t{30}}) huge_batch.add_shape(d);
  auto decoded = DecodeFloatTensor(huge_batch, {-1, 3, 30}, "observations");
  EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(decoded.status().message().find("expected shape [*,3,30]"), std::string::npos);
}

}  // namespace
}  // namespace cadp
