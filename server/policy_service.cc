#include "server/policy_service.h"

#include <memory>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"
#include "protos/tensor_codec.h"
#include "server/convert.h"
#include "server/handler.h"

namespace cadp {
namespace {

absl::StatusOr<ExecutionMode> ModeFromProto(v1::ExecutionMode m) {
  if (m == v1::EXECUTION_MODE_CENTRALIZED) return ExecutionMode::kCentralized;
  if (m == v1::EXECUTION_MODE_UNSPECIFIED || m == v1::EXECUTION_MODE_DECENTRALIZED) {
    return ExecutionMode::kDecentralized;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown execution mode ", static_cast<int>(m)));
}

}  // namespace

struct PolicyServiceImpl::Decoded {
  std::shared_ptr<Run> run;
  std::shared_ptr<const Policy> policy;
  ActInput input;
};

PolicyServiceImpl::PolicyServiceImpl(RunManager* runs, EnvironmentPool* pool,
                                     const std::atomic<bool>* draining, absl::Duration session_ttl,
                                     int max_sessions)
    : runs_(runs),
      pool_(pool),
      draining_(draining),
      session_ttl_(session_ttl),
      max_sessions_(max_sessions),
      sessions_([&] {
        ActingSessions::Options options;
        options.session_ttl = session_ttl;
        options.max_sessions = max_sessions;
        return options;
      }()) {}

absl::Status PolicyServiceImpl::NameFlags(absl::Status status) const {
  if (status.code() != absl::StatusCode::kResourceExhausted) return status;
  return absl::ResourceExhaustedError(
      absl::StrCat(status.message(), " (the server's --max_sessions=", max_sessions_,
                   ", --session_ttl_s=", absl::ToDoubleSeconds(session_ttl_), ")"));
}

absl::StatusOr<PolicyServiceImpl::Decoded> PolicyServiceImpl::Decode(
    const std::string& run_id, v1::ExecutionMode mode,
    const google::protobuf::RepeatedPtrField<std::string>& env_ids, const std::string& session_id,
    const v1::Tensor& observations, const v1::Tensor* avail_actions) {
  // States of closed environments and deleted runs go here: the pool and the run manager are
  // the service's to ask, not the core's.
  sessions_.Sweep([this](const std::string& run, const std::string& env) {
    return (!env.empty() && !pool_->Find({env}).ok()) || !runs_->Get(run).ok();
  });
  Decoded d;
  ASSIGN_OR_RETURN(d.run, runs_->Get(run_id));
  if (d.run->status().train_steps == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("run ", run_id,
                     " has no trained weights yet (no learner step); start it, or "
                     "restore a checkpoint"));
  }
  d.policy = d.run->policy();
  ActInput& in = d.input;
  in.run_id = run_id;
  ASSIGN_OR_RETURN(in.mode, ModeFromProto(mode));
  in.env_ids.assign(env_ids.begin(), env_ids.end());
  in.session_id = session_id;
  const int n = d.policy->n_agents(), o = d.policy->obs_size(), a = d.policy->n_actions();
  if (!in.env_ids.empty() && in.session_id.empty()) {
    ASSIGN_OR_RETURN(EnvironmentObservations seen, pool_->Observe(in.env_ids));
    if (seen.spec.n_agents != n || seen.spec.obs_size != o || seen.spec.n_actions != a) {
      return absl::InvalidArgumentError(absl::StrCat("environment ", in.env_ids[0], " (",
                                                     seen.scenario, ") does not match run ", run_id,
                                                     "'s scenario ", d.run->config().scenario));
    }
    in.observations = std::move(seen.observations);
    in.avail_actions = std::move(seen.avail_actions);
    in.env_resets = std::move(seen.resets);
  } else if (!in.session_id.empty() && in.env_ids.empty()) {
    ASSIGN_OR_RETURN(in.observations, DecodeFloatTensor(observations, {-1, n, o}, "observations"));
    const int64_t b = observations.shape(0);
    if (b < 1) return absl::InvalidArgumentError("observations: at least one environment");
    if (avail_actions != nullptr) {
      ASSIGN_OR_RETURN(in.avail_actions,
                       DecodeMaskTensor(*avail_actions, {b, n, a}, "avail_actions"));
    }
  }
  return d;
}

grpc::ServerUnaryReactor* PolicyServiceImpl::Act(grpc::CallbackServerContext* ctx,
                                                 const v1::ActRequest* request,
                                                 v1::ActResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(Decoded d,
                     Decode(request->run_id(), request->mode(), request->env_ids(),
                            request->session_id(), request->observations(),
                            request->has_avail_actions() ? &request->avail_actions() : nullptr));
    d.input.reset = request->reset();
    d.input.epsilon = request->epsilon();
    switch (request->action_selection()) {
      case v1::ACTION_SELECTION_UNSPECIFIED:
        break;
      case v1::ACTION_SELECTION_EPSILON_GREEDY:
        d.input.selection = ActionSelection::kEpsilonGreedy;
        break;
      case v1::ACTION_SELECTION_GREEDY:
        d.input.selection = ActionSelection::kGreedy;
        break;
      case v1::ACTION_SELECTION_SAMPLE:
        d.input.selection = ActionSelection::kSample;
        break;
      default:
        return absl::InvalidArgumentError(
            absl::StrCat("action_selection: unknown value ", request->action_selection()));
    }
    d.input.return_q_values = request->return_q_values();
    d.input.return_action_probs = request->return_action_probs();
    d.input.return_confidence = request->return_attention();
    absl::StatusOr<ActOutput> acted = sessions_.Act(*d.policy, d.input);
    if (!acted.ok()) return NameFlags(acted.status());
    const Policy& policy = *d.policy;
    const int64_t b = acted->batch, n = policy.n_agents();
    response->mutable_actions()->Assign(acted->actions.begin(), acted->actions.end());
    if (request->return_q_values()) {
      EncodeTensor(absl::MakeConstSpan(acted->q_values), {b, n, policy.n_actions()},
                   request->encoding(), response->mutable_q_values());
    }
    if (request->return_action_probs()) {
      EncodeTensor(absl::MakeConstSpan(acted->action_probs), {b, n, policy.n_actions()},
                   request->encoding(), response->mutable_action_probs());
    }
    if (request->return_attention() && policy.has_attention()) {
      EncodeTensor(absl::MakeConstSpan(acted->confidence), {b, policy.attention_heads(), n, n},
                   request->encoding(), response->mutable_attention());
    }
    if (!d.input.env_ids.empty() && request->step_environments()) {
      ASSIGN_OR_RETURN(EnvironmentBatchData batch, pool_->Step(d.input.env_ids, acted->actions));
      ToProto(batch, request->encoding(), response->mutable_batch());
    }
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* PolicyServiceImpl::GetAttention(grpc::CallbackServerContext* ctx,
                                                          const v1::GetAttentionRequest* request,
                                                          v1::GetAttentionResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(Decoded d, Decode(request->run_id(), request->mode(), request->env_ids(),
                                       request->session_id(), request->observations(), nullptr));
    absl::StatusOr<ActOutput> seen = sessions_.Attention(*d.policy, d.input);
    if (!seen.ok()) return NameFlags(seen.status());
    const int64_t n = d.policy->n_agents();
    EncodeTensor(absl::MakeConstSpan(seen->confidence),
                 {seen->batch, d.policy->attention_heads(), n, n}, request->encoding(),
                 response->mutable_attention());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* PolicyServiceImpl::CloseSession(grpc::CallbackServerContext* ctx,
                                                          const v1::CloseSessionRequest* request,
                                                          v1::CloseSessionResponse*) {
  return Handle(ctx, draining_,
                [&]() { return sessions_.CloseSession(request->run_id(), request->session_id()); });
}

grpc::ServerUnaryReactor* PolicyServiceImpl::ExportPolicy(grpc::CallbackServerContext* ctx,
                                                          const v1::ExportPolicyRequest* request,
                                                          v1::ExportPolicyResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(auto run, runs_->Get(request->run_id()));
    if (run->status().train_steps == 0) {
      return absl::FailedPreconditionError(
          absl::StrCat("run ", request->run_id(), " has no trained weights yet"));
    }
    std::shared_ptr<const Policy> policy = run->policy();
    for (const NamedTensor& t : policy->ExportDecentralized()) {
      v1::NamedTensor* p = response->add_tensors();
      p->set_name(t.name);
      EncodeTensor(absl::MakeConstSpan(t.data), t.shape, v1::TENSOR_ENCODING_BYTES,
                   p->mutable_tensor());
    }
    const AgentConfig& c = policy->config();
    const AgentInputLayout& l = policy->input_layout();
    v1::PolicyInputLayout* layout = response->mutable_input_layout();
    layout->set_n_agents(l.n_agents);
    layout->set_n_actions(l.n_actions);
    layout->set_obs_size(l.obs_size);
    layout->set_input_last_action(l.last_action_offset >= 0);
    layout->set_input_agent_id(l.agent_id_offset >= 0);
    layout->set_input_size(l.input_size);
    layout->set_agent_kind(c.kind == AgentKind::kCadp ? "cadp" : "rnn");
    layout->set_advice_path(c.advice_path == AdvicePath::kRecurrent ? "recurrent" : "head");
    layout->set_hidden_dim(c.hidden_dim);
    layout->set_attention_heads(c.attention_heads);
    layout->set_attention_embed_dim(c.attention_embed_dim);
    const bool mappo = c.architecture == AgentArchitecture::kMappo;
    layout->set_architecture(mappo ? "mappo" : "pymarl");
    layout->set_recurrent(mappo && c.recurrent);
    response->set_t_env(run->status().t_env);
    return absl::OkStatus();
  });
}

}  // namespace cadp
