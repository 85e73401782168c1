#include "core/util/json.h"

#include <cmath>
#include <cstdio>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace cadp {
namespace {

void DumpString(const std::string& s, std::string& out) {
  out.push_back('"');
  for (char c : s) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\r':
        out += "\\r";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", c);
          out += buf;
        } else {
          out.push_back(c);
        }
    }
  }
  out.push_back('"');
}

void DumpValue(const Json& v, int indent, int level, std::string& out) {
  const auto newline = [&](int l) {
    if (indent > 0) {
      out.push_back('\n');
      out.append(static_cast<size_t>(indent * l), ' ');
    }
  };
  switch (v.type()) {
    case Json::Type::kNull:
      out += "null";
      break;
    case Json::Type::kBool:
      out += v.boolean() ? "true" : "false";
      break;
    case Json::Type::kNumber: {
      const double d = v.number();
      if (!std::isfinite(d)) {
        // JSON has no NaN or infinity: a diverged loss is logged as null, so the line stays
        // parseable (a resumed run re-reads metrics.jsonl and would drop an invalid line).
        out += "null";
      } else if (std::floor(d) == d && std::fabs(d) < 9.007199254740992e15) {
        out += absl::StrCat(static_cast<int64_t>(d));
      } else {
        char buf[32];
        std::snprintf(buf, sizeof(buf), "%.17g", d);
        out += buf;
      }
      break;
    }
    case Json::Type::kString:
      DumpString(v.string(), out);
      break;
    case Json::Type::kArray: {
      out.push_back('[');
      for (size_t i = 0; i < v.items().size(); ++i) {
        if (i > 0) out.push_back(',');
        newline(level + 1);
        DumpValue(v.items()[i], indent, level + 1, out);
      }
      if (!v.items().empty()) newline(level);
      out.push_back(']');
      break;
    }
    case Json::Type::kObject: {
      out.push_back('{');
      for (size_t i = 0; i < v.members().size(); ++i) {
        if (i > 0) out.push_back(',');
        newline(level + 1);
        DumpString(v.members()[i].first, out);
        out += indent > 0 ? ": " : ":";
        DumpValue(v.members()[i].second, indent, level + 1, out);
      }
      if (!v.members().empty()) newline(level);
      out.push_back('}');
      break;
    }
  }
}

}  // namespace

Json Json::Array(std::vector<Json> items) {
  Json j;
  j.type_ = Type::kArray;
  j.items_ = std::move(items);
  return j;
}

Json Json::Object(Members members) {
  Json j;
  j.type_ = Type::kObject;
  j.members_ = std::move(members);
  return j;
}

std::string Json::Dump(int indent) const {
  std::string out;
  DumpValue(*this, indent, 0, out);
  return out;
}

const Json& Json::operator[](absl::string_view key) const {
  static const Json* null_value = new Json();
  for (const auto& [k, v] : members_) {
    if (k == key) return v;
  }
  return *null_value;
}

void Json::Set(absl::string_view key, Json value) {
  for (auto& [k, v] : members_) {
    if (k == key) {
      v = std::move(value);
      return;
    }
  }
  members_.emplace_back(std::string(key), std::move(value));
}

bool ParseJsonInteger(absl::string_view text, int64_t* out) {
  if (absl::SimpleAtoi(text, out)) return true;
  double d;
  if (absl::SimpleAtod(text, &d) && std::floor(d) == d && std::fabs(d) < 9e15) {
    *out = static_cast<int64_t>(d);
    return true;
  }
  return false;
}

}  // namespace cadp
