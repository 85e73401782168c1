#include "core/util/json.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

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

// nlohmann/json's parser: RFC 8259, stricter than the hand-written one before it.
TEST(JsonTest, ParsesStrictly) {
  for (const char* bad : {"+1", "01", ".5", "1.", R"("\u12zz")", "\"a\tb\"", "\"\xff\"", "[1] [2]",
                          "nan", "{'a': 1}", "[1, // comment\n 2]"}) {
    auto j = Json::Parse(bad);
    EXPECT_EQ(j.status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  EXPECT_EQ(Json::Parse(R"("\ud83d\ude00")")->string(), "\xf0\x9f\x98\x80");  // a surrogate pair
  EXPECT_EQ(Json::Parse("-0.5e-3")->number(), -0.0005);
  EXPECT_EQ(Json::Parse("18446744073709551615")->number(), 18446744073709551615.0);
}

TEST(JsonTest, ErrorsNameTheLineAndColumn) {
  auto j = Json::Parse("{\n  \"a\": 1,\n  \"b\": [1,,2]\n}");
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("at byte 22: parse error at line 3, column 11"),
            std::string::npos)
      << j.status();
}

TEST(JsonTest, NestingIsBounded) {
  EXPECT_TRUE(Json::Parse(std::string(65, '[') + std::string(65, ']')).ok());
  auto deep = Json::Parse(std::string(66, '[') + std::string(66, ']'));
  EXPECT_EQ(deep.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Json::Parse(std::string(100000, '[')).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(JsonTest, RepeatedKeysKeepTheFirstPlaceAndTheLastValue) {
  EXPECT_EQ(Json::Parse(R"({"a":1,"b":2,"a":3})")->Dump(), R"({"a":3,"b":2})");
}

// The number format of metrics.jsonl, config.json and status.json, which nlohmann's dump would
// change (docs/architecture.md, "Libraries we use and code we keep").
TEST(JsonTest, NumbersKeepTheFilesFormat) {
  EXPECT_EQ(Json(1000.0).Dump(), "1000");
  EXPECT_EQ(Json(-0.0).Dump(), "0");
  EXPECT_EQ(Json(0.05).Dump(), "0.050000000000000003");
  EXPECT_EQ(Json(2.5).Dump(), "2.5");
  EXPECT_EQ(Json(1e-7).Dump(), "9.9999999999999995e-08");
  EXPECT_EQ(Json(1e20).Dump(), "1e+20");
  EXPECT_EQ(Json::Parse("[1.0, 4e5, 0.25]")->Dump(), "[1,400000,0.25]");
  EXPECT_EQ(Json::Parse(R"({"e": {}, "l": [], "n": [1]})")->Dump(2),
            "{\n  \"e\": {},\n  \"l\": [],\n  \"n\": [\n    1\n  ]\n}");
}

// Files the runtime wrote (tests/fixtures/runs) parse and dump back to the same bytes: a
// metrics.jsonl rewritten on resume, and config.json and status.json (Dump(2) and a newline).
// A diverged loss must not make a metrics line unreadable (a resumed run re-parses the file).
TEST(JsonTest, NonFiniteNumbersAreWrittenAsNull) {
  const Json record = Json::Object({{"td_loss", Json(std::nan(""))},
                                    {"grad_norm", Json(std::numeric_limits<double>::infinity())},
                                    {"q", Json(-std::numeric_limits<double>::infinity())}});
  EXPECT_EQ(record.Dump(), R"({"td_loss":null,"grad_norm":null,"q":null})");
  auto parsed = Json::Parse(record.Dump());
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_TRUE((*parsed)["td_loss"].is_null());
}

TEST(JsonTest, RunFilesDumpBackToTheirBytes) {
  const std::string dir = std::string(CADP_FIXTURES_DIR) + "/runs/qplex_cadp-3m-v1/";
  auto read = [&](const std::string& name) {
    std::ifstream in(dir + name);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  };
  int lines = 0;
  for (const char* name : {"metrics.jsonl", "metrics.expected.jsonl", "events.jsonl"}) {
    std::istringstream in(read(name));
    for (std::string line; std::getline(in, line); ++lines) {
      auto j = Json::Parse(line);
      ASSERT_TRUE(j.ok()) << name << ": " << j.status();
      EXPECT_EQ(j->Dump(), line) << name;
    }
  }
  EXPECT_GT(lines, 10);
  for (const char* name : {"config.json", "status.json"}) {
    const std::string text = read(name);
    auto j = Json::Parse(text);
    ASSERT_TRUE(j.ok()) << name << ": " << j.status();
    EXPECT_EQ(j->Dump(2) + "\n", text) << name;
  }
}

}  // namespace
}  // namespace cadp
