#include "clients/cpp/policy_file.h"

#include "absl/strings/str_cat.h"
#include "clients/cpp/npz.h"
#include "core/util/json.h"
#include "core/util/status_macros.h"

namespace cadp {

std::string LayoutJson(const v1::PolicyInputLayout& l, int64_t t_env) {
  return Json::Object({{"n_agents", Json(l.n_agents())},
                       {"n_actions", Json(l.n_actions())},
                       {"obs_size", Json(l.obs_size())},
                       {"input_last_action", Json(l.input_last_action())},
                       {"input_agent_id", Json(l.input_agent_id())},
                       {"input_size", Json(l.input_size())},
                       {"agent_kind", Json(l.agent_kind())},
                       {"advice_path", Json(l.advice_path())},
                       {"hidden_dim", Json(l.hidden_dim())},
                       {"attention_heads", Json(l.attention_heads())},
                       {"attention_embed_dim", Json(l.attention_embed_dim())},
                       {"t_env", Json(t_env)}})
      .Dump();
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

absl::StatusOr<ExportedPolicy> ReadPolicyFile(const std::string& path) {
  ASSIGN_OR_RETURN(std::vector<NpyArray> arrays, ReadNpz(path));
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
      auto field = [&](const char* name, Json::Type type) -> absl::StatusOr<const Json*> {
        const Json& v = (*json)[name];
        if (v.type() != type) {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": ", kPolicyLayoutMember, " lacks field '", name, "'"));
        }
        return &v;
      };
      v1::PolicyInputLayout& l = out.layout;
      const Json* v;
      ASSIGN_OR_RETURN(v, field("n_agents", Json::Type::kNumber));
      l.set_n_agents(static_cast<int>(v->number()));
      ASSIGN_OR_RETURN(v, field("n_actions", Json::Type::kNumber));
      l.set_n_actions(static_cast<int>(v->number()));
      ASSIGN_OR_RETURN(v, field("obs_size", Json::Type::kNumber));
      l.set_obs_size(static_cast<int>(v->number()));
      ASSIGN_OR_RETURN(v, field("input_last_action", Json::Type::kBool));
      l.set_input_last_action(v->boolean());
      ASSIGN_OR_RETURN(v, field("input_agent_id", Json::Type::kBool));
      l.set_input_agent_id(v->boolean());
      ASSIGN_OR_RETURN(v, field("input_size", Json::Type::kNumber));
      l.set_input_size(static_cast<int>(v->number()));
      ASSIGN_OR_RETURN(v, field("agent_kind", Json::Type::kString));
      l.set_agent_kind(v->string());
      ASSIGN_OR_RETURN(v, field("advice_path", Json::Type::kString));
      l.set_advice_path(v->string());
      ASSIGN_OR_RETURN(v, field("hidden_dim", Json::Type::kNumber));
      l.set_hidden_dim(static_cast<int>(v->number()));
      ASSIGN_OR_RETURN(v, field("attention_heads", Json::Type::kNumber));
      l.set_attention_heads(static_cast<int>(v->number()));
      ASSIGN_OR_RETURN(v, field("attention_embed_dim", Json::Type::kNumber));
      l.set_attention_embed_dim(static_cast<int>(v->number()));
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

}  // namespace cadp
