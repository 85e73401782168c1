#include "clients/cpp/decentralized_policy.h"

#include "absl/strings/str_cat.h"
#include "clients/cpp/policy_file.h"
#include "core/agents/agent_network.h"
#include "core/util/status_macros.h"

namespace cadp {

absl::StatusOr<DecentralizedPolicy> DecentralizedPolicy::Load(const std::string& path) {
  ASSIGN_OR_RETURN(ExportedPolicy exported, ReadPolicyFile(path));
  return FromExport(exported);
}

absl::StatusOr<DecentralizedPolicy> DecentralizedPolicy::FromExport(
    const ExportedPolicy& exported) {
  const v1::PolicyInputLayout& l = exported.layout;
  AgentConfig config;
  if (l.agent_kind() == "cadp") {
    config.kind = AgentKind::kCadp;
  } else if (l.agent_kind() == "rnn") {
    config.kind = AgentKind::kRnn;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("policy layout: agent_kind '", l.agent_kind(), "' is neither cadp nor rnn"));
  }
  if (l.advice_path() == "head" || l.advice_path().empty()) {
    config.advice_path = AdvicePath::kHead;
  } else if (l.advice_path() == "recurrent") {
    config.advice_path = AdvicePath::kRecurrent;
  } else {
    return absl::InvalidArgumentError(absl::StrCat("policy layout: advice_path '", l.advice_path(),
                                                   "' is neither head nor recurrent"));
  }
  if (l.architecture() == "mappo") {
    config.architecture = AgentArchitecture::kMappo;
    config.recurrent = l.recurrent();
  } else if (!l.architecture().empty() && l.architecture() != "pymarl") {
    return absl::InvalidArgumentError(absl::StrCat("policy layout: architecture '",
                                                   l.architecture(),
                                                   "' is neither pymarl nor mappo"));
  }
  config.hidden_dim = l.hidden_dim();
  config.attention_heads = l.attention_heads();
  config.attention_embed_dim = l.attention_embed_dim();
  config.input_last_action = l.input_last_action();
  config.input_agent_id = l.input_agent_id();
  const AgentInputLayout input =
      MakeAgentInputLayout(config, l.n_agents(), l.n_actions(), l.obs_size());
  if (input.input_size != l.input_size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "policy layout: input_size ", l.input_size(), " but obs_size, the one-hots of ",
        "the last action and the agent id make ", input.input_size));
  }
  std::vector<NamedTensor> tensors;
  const ExportedPolicy::Tensor* values = nullptr;
  bool has_queries = false, has_keys = false;
  for (const ExportedPolicy::Tensor& t : exported.tensors) {
    tensors.push_back({t.name, t.shape, t.data});
    if (t.name == "att.tovalues.weight") values = &t;
    has_queries |= t.name == "att.toqueries.weight";
    has_keys |= t.name == "att.tokeys.weight";
  }
  // The decentralized forward never reads the query and key projections (c = I), so the export
  // leaves them out; core's Policy wants the full parameter list, so they come back as zeros of
  // the value projection's shape (the three are [K*E, input_size]).
  if (config.kind == AgentKind::kCadp && values != nullptr) {
    const std::vector<float> zeros(values->data.size(), 0.0f);
    if (!has_queries) tensors.push_back({"att.toqueries.weight", values->shape, zeros});
    if (!has_keys) tensors.push_back({"att.tokeys.weight", values->shape, zeros});
  }
  ASSIGN_OR_RETURN(std::shared_ptr<const Policy> policy,
                   Policy::Create(config, input, std::move(tensors),
                                  config.architecture == AgentArchitecture::kMappo
                                      ? ActionOutput::kLogits
                                      : ActionOutput::kValues));
  DecentralizedPolicy out(std::move(policy), l, exported.t_env);
  out.Reset(1);
  return out;
}

absl::Status DecentralizedPolicy::Step(absl::Span<const float> obs,
                                       absl::Span<const int32_t> last_actions,
                                       absl::Span<const float> hidden_in,
                                       absl::Span<float> hidden_out,
                                       absl::Span<float> q_out) const {
  return policy_->Step(ExecutionMode::kDecentralized, obs, last_actions, hidden_in, hidden_out,
                       q_out, {});
}

void DecentralizedPolicy::Reset(int envs) {
  envs_ = envs;
  hidden_.assign(static_cast<size_t>(envs) * n_agents() * hidden_size(), 0.0f);
  last_actions_.assign(static_cast<size_t>(envs) * n_agents(), -1);
}

absl::StatusOr<std::vector<int32_t>> DecentralizedPolicy::Act(absl::Span<const float> obs,
                                                              absl::Span<const uint8_t> avail,
                                                              std::vector<float>* q_values) {
  const size_t per_env = static_cast<size_t>(n_agents()) * obs_size();
  if (obs.empty() || obs.size() % per_env != 0) {
    return absl::InvalidArgumentError(absl::StrCat("DecentralizedPolicy::Act: ", obs.size(),
                                                   " observation values, not [E, ", n_agents(),
                                                   ", ", obs_size(), "]"));
  }
  const int envs = static_cast<int>(obs.size() / per_env);
  const size_t rows = static_cast<size_t>(envs) * n_agents();
  const int a = n_actions();
  if (!avail.empty() && avail.size() != rows * a) {
    return absl::InvalidArgumentError(absl::StrCat("DecentralizedPolicy::Act: avail_actions has ",
                                                   avail.size(), " values, expected ", rows * a));
  }
  if (envs != envs_) Reset(envs);
  std::vector<float> q(rows * a);
  std::vector<float> hidden(hidden_.size());
  RETURN_IF_ERROR(Step(obs, last_actions_, hidden_, absl::MakeSpan(hidden), absl::MakeSpan(q)));
  std::vector<int32_t> actions(rows);
  for (size_t r = 0; r < rows; ++r) {
    int choice = -1;
    for (int j = 0; j < a; ++j) {
      if ((avail.empty() || avail[r * a + j]) && (choice < 0 || q[r * a + j] > q[r * a + choice])) {
        choice = j;
      }
    }
    if (choice < 0) {
      return absl::InvalidArgumentError(absl::StrCat("DecentralizedPolicy::Act: agent ",
                                                     r % n_agents(), " of environment ",
                                                     r / n_agents(), " has no available action"));
    }
    actions[r] = choice;
  }
  // The state advances only when every agent could act.
  hidden_ = std::move(hidden);
  last_actions_ = actions;
  if (q_values != nullptr) *q_values = std::move(q);
  return actions;
}

}  // namespace cadp
