// Json: a small JSON value for config files (config.json, cadp-train --config), status.json and
// metrics.jsonl: nlohmann/json's strict parser (RFC 8259) feeding our value type, and our compact
// writer, whose number format is the one those files have always had (docs/architecture.md,
// "Libraries we use and code we keep").
//
// Numbers are doubles (integers up to 2^53 are exact); Dump() writes integral values as integers
// and others with 17 significant digits ("%.17g"), NaN and infinities as null (JSON has neither).
// Object keys keep insertion order; a repeated key keeps its first position and its last value. Parse() returns INVALID_ARGUMENT naming the
// byte offset (and line and column) of the first error; containers nest at most 65 deep.
// A value type; not thread-safe.
//
// Example:
//   ASSIGN_OR_RETURN(Json config, Json::Parse(R"({"agent": {"hidden_dim": 64}})"));
//   int hidden = static_cast<int>(config["agent"]["hidden_dim"].number());
//   std::string line = Json::Object({{"t_env", Json(1000)}}).Dump();  // {"t_env":1000}
#ifndef CADP_CORE_UTIL_JSON_H_
#define CADP_CORE_UTIL_JSON_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace cadp {

class Json {
 public:
  enum class Type { kNull, kBool, kNumber, kString, kArray, kObject };
  using Members = std::vector<std::pair<std::string, Json>>;

  Json() = default;
  Json(bool b) : type_(Type::kBool), bool_(b) {}        // NOLINT: implicit by design
  Json(double d) : type_(Type::kNumber), number_(d) {}  // NOLINT
  Json(int i) : type_(Type::kNumber), number_(i) {}     // NOLINT
  Json(int64_t i) : type_(Type::kNumber), number_(static_cast<double>(i)) {}  // NOLINT
  Json(const char* s) : type_(Type::kString), string_(s) {}                   // NOLINT
  Json(std::string s) : type_(Type::kString), string_(std::move(s)) {}        // NOLINT
  static Json Array(std::vector<Json> items = {});
  static Json Object(Members members = {});

  static absl::StatusOr<Json> Parse(absl::string_view text);
  // Compact single-line form (what metrics.jsonl needs); `indent` > 0 pretty-prints.
  std::string Dump(int indent = 0) const;

  Type type() const { return type_; }
  bool is_null() const { return type_ == Type::kNull; }
  bool is_object() const { return type_ == Type::kObject; }
  bool boolean() const { return bool_; }
  double number() const { return number_; }
  const std::string& string() const { return string_; }
  const std::vector<Json>& items() const { return items_; }
  const Members& members() const { return members_; }

  // Object access: the member named `key`, or a null value when absent.
  const Json& operator[](absl::string_view key) const;
  // Sets (or replaces) member `key` of an object.
  void Set(absl::string_view key, Json value);
  void Append(Json value) { items_.push_back(std::move(value)); }

 private:
  Type type_ = Type::kNull;
  bool bool_ = false;
  double number_ = 0;
  std::string string_;
  std::vector<Json> items_;
  Members members_;
};

// An integer given as text from JSON or a command line: "400000", and also "4e5" or "400000.0",
// which JSON writers produce for integers held in doubles. False for anything else.
bool ParseJsonInteger(absl::string_view text, int64_t* out);

}  // namespace cadp

#endif  // CADP_CORE_UTIL_JSON_H_
