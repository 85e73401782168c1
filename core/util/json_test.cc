#include "core/util/json.h"

#include "gtest/gtest.h"

namespace cadp {
namespace {

TEST(JsonTest, ParsesAndDumpsRoundTrip) {
  auto j = Json::Parse(R"( {"a": 1, "b": [true, false, null, -2.5e3], "c": {"d": "x\"y\n\u00e9"}} )");
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ((*j)["a"].number(), 1);
  EXPECT_EQ((*j)["b"].items().size(), 4u);
  EXPECT_EQ((*j)["b"].items()[3].number(), -2500);
  EXPECT_EQ((*j)["c"]["d"].string(), "x\"y\n\xc3\xa9");
  EXPECT_TRUE((*j)["missing"].is_null());
  auto again = Json::Parse(j->Dump());
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->Dump(), j->Dump());
  EXPECT_EQ(Json::Parse(j->Dump(2))->Dump(), j->Dump());
}

TEST(JsonTest, NumbersKeepPrecision) {
  EXPECT_EQ(Json(int64_t{1234567890123}).Dump(), "1234567890123");
  EXPECT_EQ(Json(0.1).Dump(), "0.10000000000000001");
  EXPECT_EQ(Json::Parse(Json(0.1).Dump())->number(), 0.1);
}

TEST(JsonTest, RejectsMalformedInputWithAPosition) {
  for (const char* bad : {"", "{", "{\"a\" 1}", "[1,]", "tru", "{\"a\":1} x", "\"abc", "1e999"}) {
    auto j = Json::Parse(bad);
    EXPECT_EQ(j.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(j.status().message().find("byte"), std::string::npos);
  }
}

TEST(JsonTest, SetReplacesAndKeepsOrder) {
  Json o = Json::Object();
  o.Set("z", 1);
  o.Set("a", 2);
  o.Set("z", 3);
  EXPECT_EQ(o.Dump(), R"({"z":3,"a":2})");
}

}  // namespace
}  // namespace cadp
