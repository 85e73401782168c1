#include "server/policy_service.h"

#include <algorithm>
#include <limits>

#include "absl/strings/str_cat.h"
#include "core/runtime/action_selection.h"
#include "core/util/status_macros.h"
#include "protos/tensor_codec.h"
#include "server/convert.h"
#include "server/handler.h"

namespace cadp {
namespace {

absl::StatusOr<ExecutionMode> ModeFromProto(v1::ExecutionMode m, const Policy& policy) {
  if (m == v1::EXECUTION_MODE_CENTRALIZED) {
    if (!policy.has_attention()) {
      return absl::FailedPreconditionError(
          "EXECUTION_MODE_CENTRALIZED needs a CADP agent; this run's agent acts decentralized "
          "only");
    }
    return ExecutionMode::kCentralized;
  }
  if (m == v1::EXECUTION_MODE_UNSPECIFIED || m == v1::EXECUTION_MODE_DECENTRALIZED) {
    return ExecutionMode::kDecentralized;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown execution mode ", static_cast<int>(m)));
}

const char* ModeKey(ExecutionMode m) { return m == ExecutionMode::kCentralized ? "c" : "d"; }

}  // namespace

absl::StatusOr<std::shared_ptr<PolicyServiceImpl::ActorState>> PolicyServiceImpl::State(
    const std::string& key, bool create, const std::string& run_id, const std::string& env_id) {
  absl::MutexLock lock(&mu_);
  auto it = states_.find(key);
  if (it != states_.end()) return it->second;
  if (!create) return nullptr;
  if (env_id.empty()) {
    int sessions = 0;
    for (const auto& [k, st] : states_) sessions += st->env_id.empty() ? 1 : 0;
    if (sessions >= max_sessions_) {
      return absl::ResourceExhaustedError(absl::StrCat(
          sessions, " sessions are open, the server's limit (--max_sessions=", max_sessions_,
          "); close some with CloseSession, or let idle ones expire (--session_ttl_s)"));
    }
  }
  auto state = std::make_shared<ActorState>();
  state->run_id = run_id;
  state->env_id = env_id;
  states_.emplace(key, state);
  return state;
}

void PolicyServiceImpl::Sweep() {
  const absl::Time now = absl::Now();
  std::vector<std::pair<std::string, std::shared_ptr<ActorState>>> candidates;
  {
    absl::MutexLock lock(&mu_);
    // Expired sessions on every call (their TTL is a promise); the rest at most once a second.
    const bool full = now - last_sweep_ >= absl::Seconds(1);
    if (full) last_sweep_ = now;
    for (auto it = states_.begin(); it != states_.end();) {
      bool expired = false;
      if (it->second->mu.TryLock()) {
        expired = it->second->session && now - it->second->last_used > session_ttl_;
        it->second->mu.Unlock();
      }
      if (!expired && full) candidates.push_back(*it);
      it = expired ? states_.erase(it) : std::next(it);
    }
  }
  // Environment and run lookups take their own locks: done outside mu_.
  std::vector<std::string> gone;
  for (const auto& [key, st] : candidates) {
    const bool env_gone = !st->env_id.empty() && !pool_->Find({st->env_id}).ok();
    if (env_gone || !runs_->Get(st->run_id).ok()) gone.push_back(key);
  }
  if (gone.empty()) return;
  absl::MutexLock lock(&mu_);
  for (const std::string& key : gone) states_.erase(key);
}

absl::Status PolicyServiceImpl::DoAct(const v1::ActRequest& request, bool update_state,
                                      v1::ActResponse* response,
                                      std::vector<float>* confidence_out) {
  Sweep();
  ASSIGN_OR_RETURN(auto run, runs_->Get(request.run_id()));
  const RunStatus status = run->status();
  if (status.train_steps == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("run ", request.run_id(),
                     " has no trained weights yet (no learner step); start it, or "
                     "restore a checkpoint"));
  }
  std::shared_ptr<const Policy> policy = run->policy();
  ASSIGN_OR_RETURN(ExecutionMode mode, ModeFromProto(request.mode(), *policy));
  if (request.epsilon() < 0 || request.epsilon() > 1 || !(request.epsilon() == request.epsilon())) {
    return absl::InvalidArgumentError("epsilon must be in [0, 1]");
  }
  const bool has_envs = request.env_ids_size() > 0, has_session = !request.session_id().empty();
  if (has_envs == has_session) {
    return absl::InvalidArgumentError(
        "give either env_ids (server-owned environments) or session_id with observations");
  }
  const int n = policy->n_agents(), o = policy->obs_size(), a = policy->n_actions();
  const int h = policy->hidden_size();
  std::vector<float> obs;
  std::vector<uint8_t> avail;
  std::vector<uint64_t> resets;
  int b = 0;
  std::string key;
  std::vector<std::string> env_ids(request.env_ids().begin(), request.env_ids().end());
  if (has_envs) {
    if (request.reset()) {
      return absl::InvalidArgumentError(
          "reset applies to sessions; reset environments with "
          "EnvironmentService.ResetEnvironments");
    }
    ASSIGN_OR_RETURN(auto handles, pool_->Find(env_ids));
    b = static_cast<int>(handles.size());
    obs.resize(static_cast<size_t>(b) * n * o);
    avail.resize(static_cast<size_t>(b) * n * a);
    for (int e = 0; e < b; ++e) {
      EnvironmentHandle& env = *handles[e];
      absl::MutexLock lock(&env.mu);
      const EnvironmentSpec& s = env.env->spec();
      if (s.n_agents != n || s.obs_size != o || s.n_actions != a) {
        return absl::InvalidArgumentError(
            absl::StrCat("environment ", env.env_id, " (", env.scenario, ") does not match run ",
                         request.run_id(), "'s scenario ", run->config().scenario));
      }
      if (env.env->needs_reset()) {
        return absl::FailedPreconditionError(absl::StrCat(
            "environment ", env.env_id, " must be reset (ResetEnvironments) before acting"));
      }
      env.env->WriteObservations(
          absl::MakeSpan(obs).subspan(static_cast<size_t>(e) * n * o, n * o));
      env.env->WriteAvailActions(
          absl::MakeSpan(avail).subspan(static_cast<size_t>(e) * n * a, n * a));
      resets.push_back(env.resets);
    }
  } else {
    ASSIGN_OR_RETURN(obs, DecodeFloatTensor(request.observations(), {-1, n, o}, "observations"));
    b = static_cast<int>(request.observations().shape(0));
    if (b < 1) return absl::InvalidArgumentError("observations: at least one environment");
    if (request.has_avail_actions()) {
      ASSIGN_OR_RETURN(avail,
                       DecodeMaskTensor(request.avail_actions(), {b, n, a}, "avail_actions"));
      for (int row = 0; row < b * n; ++row) {
        bool any = false;
        for (int j = 0; j < a; ++j) any |= avail[row * a + j] != 0;
        if (!any) {
          return absl::InvalidArgumentError(absl::StrCat(
              "avail_actions: agent ", row % n, " of environment ", row / n, " has no action"));
        }
      }
    } else {
      avail.assign(static_cast<size_t>(b) * n * a, 1);
    }
    key = absl::StrCat(request.run_id(), "|session|", request.session_id(), "|", ModeKey(mode));
  }

  // One recurrent state per environment (or one per session, holding its B environments),
  // locked in key order so concurrent calls on overlapping environments cannot deadlock.
  std::vector<std::string> keys;
  if (has_envs) {
    for (const std::string& id : env_ids) {
      keys.push_back(absl::StrCat(request.run_id(), "|env|", id, "|", ModeKey(mode)));
    }
  } else {
    keys.push_back(key);
  }
  std::vector<std::shared_ptr<ActorState>> states;
  for (size_t i = 0; i < keys.size(); ++i) {
    ASSIGN_OR_RETURN(auto state, State(keys[i], has_envs || request.reset(), request.run_id(),
                                       has_envs ? env_ids[i] : std::string()));
    states.push_back(std::move(state));
    if (states.back() == nullptr) {
      return absl::NotFoundError(absl::StrCat("unknown or expired session '", request.session_id(),
                                              "'; start one with reset=true"));
    }
  }
  std::vector<size_t> order(states.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t x, size_t y) { return keys[x] < keys[y]; });
  for (size_t i : order) states[i]->mu.Lock();
  struct Unlock {
    std::vector<std::shared_ptr<ActorState>>& states;
    ~Unlock() {
      for (auto& st : states) st->mu.Unlock();
    }
  } unlock{states};

  const size_t rows = static_cast<size_t>(b) * n;
  const size_t rows_per_state = has_envs ? static_cast<size_t>(n) : rows;
  for (size_t i = 0; i < states.size(); ++i) {
    ActorState& st = *states[i];
    st.session = has_session;
    st.last_used = absl::Now();
    const bool fresh = st.hidden.size() != rows_per_state * h;
    if (has_session && !request.reset() && fresh) {
      return absl::InvalidArgumentError(
          absl::StrCat("session '", request.session_id(), "' holds ", st.last_actions.size() / n,
                       " environments, the observations ", b, "; send reset=true to start over"));
    }
    // A new session, a reset request, or an environment reset since the last call: a new
    // episode with zero recurrent state and no last actions.
    if (fresh || (has_session && request.reset()) || (has_envs && st.resets.at(0) != resets[i])) {
      st.hidden.assign(rows_per_state * h, 0.0f);
      st.last_actions.assign(rows_per_state, -1);
      st.resets.assign(1, has_envs ? resets[i] : 0);
    }
  }
  std::vector<float> hidden_in(rows * h), hidden_out(rows * h), q(rows * a);
  std::vector<int32_t> last_actions(rows);
  for (size_t i = 0; i < states.size(); ++i) {
    std::copy(states[i]->hidden.begin(), states[i]->hidden.end(),
              hidden_in.begin() + i * rows_per_state * h);
    std::copy(states[i]->last_actions.begin(), states[i]->last_actions.end(),
              last_actions.begin() + i * rows_per_state);
  }
  std::vector<float> confidence;
  const bool want_confidence =
      (request.return_attention() || confidence_out != nullptr) && policy->has_attention();
  if (want_confidence)
    confidence.resize(static_cast<size_t>(b) * policy->attention_heads() * n * n);
  RETURN_IF_ERROR(policy->Step(mode, obs, last_actions, hidden_in, absl::MakeSpan(hidden_out),
                               absl::MakeSpan(q), absl::MakeSpan(confidence), avail));
  if (confidence_out != nullptr) {
    if (!policy->has_attention()) {
      return absl::FailedPreconditionError("attention exists only for CADP agents");
    }
    *confidence_out = confidence;
    return absl::OkStatus();  // GetAttention: the state is not advanced
  }
  std::vector<int32_t> actions(rows);
  {
    absl::MutexLock rng_lock(&mu_);
    // Greedy requests draw nothing from the shared stream.
    for (size_t r = 0; r < rows; ++r) {
      Rng none(0);
      actions[r] = SelectAction(&q[r * a], &avail[r * a], a, request.epsilon(),
                                request.epsilon() > 0 ? rng_ : none);
    }
  }
  if (update_state) {
    for (size_t i = 0; i < states.size(); ++i) {
      std::copy_n(hidden_out.begin() + i * rows_per_state * h, rows_per_state * h,
                  states[i]->hidden.begin());
      std::copy_n(actions.begin() + i * rows_per_state, rows_per_state,
                  states[i]->last_actions.begin());
    }
  }
  response->mutable_actions()->Assign(actions.begin(), actions.end());
  if (request.return_q_values()) {
    EncodeTensor(absl::MakeConstSpan(q), {b, n, a}, request.encoding(),
                 response->mutable_q_values());
  }
  if (request.return_attention() && policy->has_attention()) {
    EncodeTensor(absl::MakeConstSpan(confidence), {b, policy->attention_heads(), n, n},
                 request.encoding(), response->mutable_attention());
  }
  if (has_envs && request.step_environments()) {
    ASSIGN_OR_RETURN(EnvironmentBatchData batch, pool_->Step(env_ids, actions));
    ToProto(batch, request.encoding(), response->mutable_batch());
  }
  return absl::OkStatus();
}

grpc::ServerUnaryReactor* PolicyServiceImpl::Act(grpc::CallbackServerContext* ctx,
                                                 const v1::ActRequest* request,
                                                 v1::ActResponse* response) {
  return Handle(ctx, draining_, [&]() { return DoAct(*request, true, response, nullptr); });
}

grpc::ServerUnaryReactor* PolicyServiceImpl::GetAttention(grpc::CallbackServerContext* ctx,
                                                          const v1::GetAttentionRequest* request,
                                                          v1::GetAttentionResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    v1::ActRequest act;
    act.set_run_id(request->run_id());
    act.set_mode(request->mode());
    *act.mutable_env_ids() = request->env_ids();
    act.set_session_id(request->session_id());
    *act.mutable_observations() = request->observations();
    // A session that does not exist yet gets a fresh (zero) recurrent state for this query.
    if (!request->session_id().empty()) {
      const std::string key =
          absl::StrCat(request->run_id(), "|session|", request->session_id(), "|",
                       request->mode() == v1::EXECUTION_MODE_CENTRALIZED ? "c" : "d");
      ASSIGN_OR_RETURN(auto existing, State(key, false));
      act.set_reset(existing == nullptr);
    }
    v1::ActResponse unused;
    std::vector<float> confidence;
    RETURN_IF_ERROR(DoAct(act, false, &unused, &confidence));
    ASSIGN_OR_RETURN(auto run, runs_->Get(request->run_id()));
    std::shared_ptr<const Policy> policy = run->policy();
    const int64_t n = policy->n_agents(), heads = policy->attention_heads();
    const int64_t b = static_cast<int64_t>(confidence.size()) / (heads * n * n);
    EncodeTensor(absl::MakeConstSpan(confidence), {b, heads, n, n}, request->encoding(),
                 response->mutable_attention());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* PolicyServiceImpl::CloseSession(grpc::CallbackServerContext* ctx,
                                                          const v1::CloseSessionRequest* request,
                                                          v1::CloseSessionResponse*) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    const std::string prefix =
        absl::StrCat(request->run_id(), "|session|", request->session_id(), "|");
    absl::MutexLock lock(&mu_);
    int erased = 0;
    for (auto it = states_.lower_bound(prefix);
         it != states_.end() && it->first.compare(0, prefix.size(), prefix) == 0;) {
      it = states_.erase(it);
      ++erased;
    }
    if (erased == 0) {
      return absl::NotFoundError(absl::StrCat("unknown or expired session '", request->session_id(),
                                              "' of run ", request->run_id()));
    }
    return absl::OkStatus();
  });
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
    response->set_t_env(run->status().t_env);
    return absl::OkStatus();
  });
}

}  // namespace cadp
