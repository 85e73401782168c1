#include "clients/cpp/policy_file.h"

#include "absl/strings/str_cat.h"
#include "clients/cpp/npz.h"
#include "core/util/json.h"
#include "core/util/status_macros.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"

namespace cadp {

namespace {

using google::protobuf::FieldDescriptor;

// The layout's scalar fields (bool, string, int32, int64), in proto order.
std::vector<const FieldDescriptor*> LayoutFields() {
  std::vector<const FieldDescriptor*> fields;
  const google::protobuf::Descriptor* d = v1::PolicyInputLayout::descriptor();
  for (int k = 0; k < d->field_count(); ++k) {
    const FieldDescriptor* f = d->field(k);
    const auto t = f->cpp_type();
    if (!f->is_repeated() &&
        (t == FieldDescriptor::CPPTYPE_BOOL || t == FieldDescriptor::CPPTYPE_STRING ||
         t == FieldDescriptor::CPPTYPE_INT32 || t == FieldDescriptor::CPPTYPE_INT64)) {
      fields.push_back(f);
    }
  }
  return fields;
}

Json::Type JsonType(const FieldDescriptor* f) {
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_BOOL:
      return Json::Type::kBool;
    case FieldDescriptor::CPPTYPE_STRING:
      return Json::Type::kString;
    default:
      return Json::Type::kNumber;
  }
}

}  // namespace

std::string LayoutJson(const v1::PolicyInputLayout& layout, int64_t t_env) {
  const google::protobuf::Reflection* r = layout.GetReflection();
  Json out = Json::Object();
  for (const FieldDescriptor* f : LayoutFields()) {
    switch (f->cpp_type()) {
      case FieldDescriptor::CPPTYPE_BOOL:
        out.Set(f->name(), Json(r->GetBool(layout, f)));
        break;
      case FieldDescriptor::CPPTYPE_STRING:
        out.Set(f->name(), Json(r->GetString(layout, f)));
        break;
      case FieldDescriptor::CPPTYPE_INT32:
        out.Set(f->name(), Json(r->GetInt32(layout, f)));
        break;
      default:
        out.Set(f->name(), Json(r->GetInt64(layout, f)));
        break;
    }
  }
  out.Set("t_env", Json(t_env));
  return out.Dump();
}

absl::Status WritePolicyFile(const std::string& path, const ExportedPolicy& policy) {
  std::vector<NpyArray> arrays;
  for (const ExportedPolicy::Tensor& t : policy.tensors) {
    arrays.push_back(NpyArray::Float(t.name, t.shape, t.data));
  }
  const std::string layout = LayoutJson(policy.layout, policy.t_env);
  arrays.push_back(NpyArray::Bytes(kPolicyLayoutMember, {layout.begin(), layout.end()}));
  return WriteNpz(path, arrays);
}

namespace {

// The policy in a file's arrays; `path` (or the bytes' origin) prefixes the errors.
absl::StatusOr<ExportedPolicy> PolicyFromArrays(std::vector<NpyArray> arrays,
                                                const std::string& path) {
  ExportedPolicy out;
  bool has_layout = false;
  for (NpyArray& a : arrays) {
    if (a.name == kPolicyLayoutMember) {
      if (a.type != NpyArray::Type::kUint8) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": ", kPolicyLayoutMember, " is not a uint8 array"));
      }
      const std::string text(a.bytes.begin(), a.bytes.end());
      auto json = Json::Parse(text);
      if (!json.ok() || !json->is_object()) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": ", kPolicyLayoutMember, " is not a JSON object: ", text));
      }
      // Every PolicyInputLayout field by its proto name, typed as JSON writes it.
      const google::protobuf::Reflection* reflection = out.layout.GetReflection();
      for (const google::protobuf::FieldDescriptor* f : LayoutFields()) {
        const Json& v = (*json)[f->name()];
        const Json::Type want = JsonType(f);
        // A writer may spell a flag 0/1 (numpy's bool_ through int()).
        if (want == Json::Type::kBool && v.type() == Json::Type::kNumber) {
          reflection->SetBool(&out.layout, f, v.number() != 0);
          continue;
        }
        if (v.type() != want) {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": ", kPolicyLayoutMember, " lacks field '", f->name(), "'"));
        }
        if (f->cpp_type() == FieldDescriptor::CPPTYPE_BOOL) {
          reflection->SetBool(&out.layout, f, v.boolean());
        } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_STRING) {
          reflection->SetString(&out.layout, f, v.string());
        } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_INT32) {
          reflection->SetInt32(&out.layout, f, static_cast<int32_t>(v.number()));
        } else {
          reflection->SetInt64(&out.layout, f, static_cast<int64_t>(v.number()));
        }
      }
      const Json& t_env = (*json)["t_env"];
      out.t_env = t_env.type() == Json::Type::kNumber ? static_cast<int64_t>(t_env.number()) : 0;
      has_layout = true;
      continue;
    }
    if (a.type != NpyArray::Type::kFloat32) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": tensor ", a.name, " is not a float array"));
    }
    out.tensors.push_back({a.name, a.shape, std::move(a.floats)});
  }
  if (!has_layout) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": no ", kPolicyLayoutMember, " member (not a cadp policy file)"));
  }
  return out;
}

}  // namespace

absl::StatusOr<ExportedPolicy> ReadPolicyFile(const std::string& path) {
  ASSIGN_OR_RETURN(std::vector<NpyArray> arrays, ReadNpz(path));
  return PolicyFromArrays(std::move(arrays), path);
}

absl::StatusOr<ExportedPolicy> ParsePolicyFile(absl::string_view bytes, const std::string& origin) {
  ASSIGN_OR_RETURN(std::vector<NpyArray> arrays, ParseNpz(bytes, origin));
  return PolicyFromArrays(std::move(arrays), origin);
}

}  // namespace cadp
