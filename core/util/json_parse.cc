// Json::Parse: nlohmann/json's parser feeding our value type. Apart from json.cc (the value and
// its writer) so that the parser's templates do not change how the writer is compiled: with them
// in one file, Dump() measured 1.2 to 1.7 times slower (bench/file_formats_ab.py).
#include <algorithm>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/util/json.h"

namespace cadp {
namespace {

constexpr size_t kMaxNesting = 65;  // what the hand-written parser before it allowed

// Builds a Json from nlohmann/json's SAX events: nlohmann's parser (RFC 8259: no leading '+' or
// zeros, escaped control characters, checked \u escapes, surrogate pairs and UTF-8) with our value
// type, whose Dump() keeps the number format the files were written in (docs/architecture.md,
// "Libraries we use and code we keep"). Containers being filled are on a stack, innermost last;
// a finished one moves into its parent.
class Builder final : public nlohmann::json_sax<nlohmann::json> {
 public:
  bool null() override { return Put(Json()); }
  bool boolean(bool b) override { return Put(Json(b)); }
  bool number_integer(number_integer_t v) override { return Put(Json(int64_t{v})); }
  bool number_unsigned(number_unsigned_t v) override { return Put(Json(static_cast<double>(v))); }
  bool number_float(number_float_t v, const string_t&) override { return Put(Json(v)); }
  bool string(string_t& s) override { return Put(Json(std::move(s))); }
  bool binary(binary_t&) override { return false; }  // only in binary formats, not in JSON
  bool start_object(std::size_t) override { return Open(Json::Object()); }
  bool key(string_t& k) override {
    keys_.back() = std::move(k);
    return true;
  }
  bool end_object() override { return Close(); }
  bool start_array(std::size_t) override { return Open(Json::Array()); }
  bool end_array() override { return Close(); }
  bool parse_error(std::size_t at, const std::string&,
                   const nlohmann::detail::exception& e) override {
    // `at` counts the bytes read, the offending one (or the end) included; e.what() is
    // "[json.exception.parse_error.101] parse error at line 1, column 4: ...".
    absl::string_view what = e.what();
    what.remove_prefix(std::min(what.size(), what.find("] ") + 2));
    error_ = absl::InvalidArgumentError(
        absl::StrCat("invalid JSON at byte ", at > 0 ? at - 1 : 0, ": ", what));
    return false;
  }

  absl::StatusOr<Json> Result() && {
    if (!error_.ok()) return error_;
    return std::move(root_);
  }

 private:
  bool Put(Json value) {
    if (open_.empty()) {
      root_ = std::move(value);
    } else if (open_.back().is_object()) {
      open_.back().Set(keys_.back(), std::move(value));
    } else {
      open_.back().Append(std::move(value));
    }
    return true;
  }
  bool Open(Json container) {
    if (open_.size() >= kMaxNesting) {
      error_ = absl::InvalidArgumentError(
          absl::StrCat("invalid JSON: containers nested more than ", kMaxNesting, " deep"));
      return false;
    }
    open_.push_back(std::move(container));
    keys_.emplace_back();
    return true;
  }
  bool Close() {
    Json done = std::move(open_.back());
    open_.pop_back();
    keys_.pop_back();
    return Put(std::move(done));
  }

  Json root_;
  std::vector<Json> open_;
  std::vector<std::string> keys_;  // per open container: the key of the member being parsed
  absl::Status error_;
};

}  // namespace

absl::StatusOr<Json> Json::Parse(absl::string_view text) {
  Builder builder;
  nlohmann::json::sax_parse(text.begin(), text.end(), &builder);
  return std::move(builder).Result();
}

}  // namespace cadp
