#include "clients/cpp/client.h"

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/security/credentials.h"
#include "protos/tensor_codec.h"

namespace cadp {
namespace {

absl::Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
}

absl::StatusOr<std::string> ReadPemFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  if (in) text << in.rdbuf();
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  return text.str();
}

}  // namespace

namespace {

ClientOptions WithTimeout(absl::Duration timeout) {
  ClientOptions options;
  options.timeout = timeout;
  return options;
}

}  // namespace

Client::Client(const std::string& address, absl::Duration timeout)
    : Client(address, WithTimeout(timeout), grpc::InsecureChannelCredentials()) {}

Client::Client(const std::string& address, const ClientOptions& options,
               std::shared_ptr<grpc::ChannelCredentials> credentials)
    : timeout_(options.timeout) {
  std::string token = options.token;
  if (const char* from_environment = std::getenv("CADP_TOKEN");
      token.empty() && from_environment != nullptr) {
    token = from_environment;
  }
  if (!token.empty()) authorization_ = absl::StrCat("Bearer ", token);
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  channel_ = grpc::CreateCustomChannel(address, std::move(credentials), args);
  environment_ = v1::EnvironmentService::NewStub(channel_);
  policy_ = v1::PolicyService::NewStub(channel_);
  training_ = v1::TrainingService::NewStub(channel_);
  health_ = grpc::health::v1::Health::NewStub(channel_);
}

absl::StatusOr<std::unique_ptr<Client>> Client::Create(const std::string& address,
                                                       const ClientOptions& options) {
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("a TLS client certificate and its key go together");
  }
  if (options.tls_ca_file.empty()) {
    if (!options.tls_cert_file.empty()) {
      return absl::InvalidArgumentError("a TLS client certificate needs the CA file too");
    }
    return std::unique_ptr<Client>(
        new Client(address, options, grpc::InsecureChannelCredentials()));
  }
  grpc::SslCredentialsOptions ssl;
  ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadPemFile(options.tls_ca_file));
  if (!options.tls_cert_file.empty()) {
    ASSIGN_OR_RETURN(ssl.pem_cert_chain, ReadPemFile(options.tls_cert_file));
    ASSIGN_OR_RETURN(ssl.pem_private_key, ReadPemFile(options.tls_key_file));
  }
  return std::unique_ptr<Client>(new Client(address, options, grpc::SslCredentials(ssl)));
}

std::unique_ptr<grpc::ClientContext> Client::NewContext() const { return NewContext(timeout_); }

std::unique_ptr<grpc::ClientContext> Client::NewContext(absl::Duration timeout) const {
  auto ctx = std::make_unique<grpc::ClientContext>();
  if (timeout != absl::InfiniteDuration()) {
    ctx->set_deadline(absl::ToChronoTime(absl::Now() + timeout));
  }
  if (!authorization_.empty()) ctx->AddMetadata("authorization", authorization_);
  return ctx;
}

absl::StatusOr<std::string> Client::Health(const std::string& service) {
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  RETURN_IF_ERROR(FromGrpc(health_->Check(NewContext().get(), request, &response)));
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
}

absl::StatusOr<std::vector<v1::Scenario>> Client::ListScenarios(const std::string& prefix) {
  v1::ListScenariosRequest request;
  request.set_prefix(prefix);
  v1::ListScenariosResponse response;
  RETURN_IF_ERROR(FromGrpc(environment_->ListScenarios(NewContext().get(), request, &response)));
  return std::vector<v1::Scenario>(response.scenarios().begin(), response.scenarios().end());
}

absl::StatusOr<v1::Scenario> Client::GetScenario(const std::string& name) {
  ASSIGN_OR_RETURN(auto scenarios, ListScenarios(name));
  for (const auto& s : scenarios) {
    if (s.name() == name) return s;
  }
  return absl::NotFoundError(absl::StrCat("unknown scenario '", name, "'"));
}

absl::StatusOr<CreatedEnvironments> Client::CreateEnvironments(
    const std::string& scenario, int count, uint64_t seed,
    const std::map<std::string, std::string>& options, bool record_frames) {
  v1::CreateEnvironmentsRequest request;
  request.set_scenario(scenario);
  request.set_count(count);
  request.set_seed(seed);
  request.mutable_options()->insert(options.begin(), options.end());
  request.set_record_frames(record_frames);
  v1::CreateEnvironmentsResponse response;
  RETURN_IF_ERROR(
      FromGrpc(environment_->CreateEnvironments(NewContext().get(), request, &response)));
  return CreatedEnvironments{{response.env_ids().begin(), response.env_ids().end()},
                             response.spec()};
}

absl::StatusOr<EnvBatch> Client::ResetEnvironments(const std::vector<std::string>& env_ids,
                                                   const std::vector<uint64_t>& seeds) {
  v1::ResetEnvironmentsRequest request;
  request.mutable_env_ids()->Assign(env_ids.begin(), env_ids.end());
  request.mutable_seeds()->Assign(seeds.begin(), seeds.end());
  v1::ResetEnvironmentsResponse response;
  RETURN_IF_ERROR(
      FromGrpc(environment_->ResetEnvironments(NewContext().get(), request, &response)));
  return DecodeBatch(response.batch());
}

absl::StatusOr<EnvBatch> Client::StepEnvironments(const std::vector<std::string>& env_ids,
                                                  const std::vector<int32_t>& actions) {
  v1::StepEnvironmentsRequest request;
  request.mutable_env_ids()->Assign(env_ids.begin(), env_ids.end());
  request.mutable_actions()->Assign(actions.begin(), actions.end());
  v1::StepEnvironmentsResponse response;
  RETURN_IF_ERROR(FromGrpc(environment_->StepEnvironments(NewContext().get(), request, &response)));
  return DecodeBatch(response.batch());
}

absl::StatusOr<v1::GetEnvironmentStatsResponse> Client::GetEnvironmentStats(
    const std::vector<std::string>& env_ids) {
  v1::GetEnvironmentStatsRequest request;
  request.mutable_env_ids()->Assign(env_ids.begin(), env_ids.end());
  v1::GetEnvironmentStatsResponse response;
  RETURN_IF_ERROR(
      FromGrpc(environment_->GetEnvironmentStats(NewContext().get(), request, &response)));
  return response;
}

absl::StatusOr<v1::GetFramesResponse> Client::GetFrames(const std::string& env_id) {
  v1::GetFramesRequest request;
  request.set_env_id(env_id);
  v1::GetFramesResponse response;
  RETURN_IF_ERROR(FromGrpc(environment_->GetFrames(NewContext().get(), request, &response)));
  return response;
}

absl::Status Client::CloseEnvironments(const std::vector<std::string>& env_ids) {
  v1::CloseEnvironmentsRequest request;
  request.mutable_env_ids()->Assign(env_ids.begin(), env_ids.end());
  v1::CloseEnvironmentsResponse response;
  return FromGrpc(environment_->CloseEnvironments(NewContext().get(), request, &response));
}

// ---- TrainingService ----

absl::StatusOr<std::vector<v1::Preset>> Client::ListPresets() {
  v1::ListPresetsResponse response;
  RETURN_IF_ERROR(
      FromGrpc(training_->ListPresets(NewContext().get(), v1::ListPresetsRequest(), &response)));
  return std::vector<v1::Preset>(response.presets().begin(), response.presets().end());
}

absl::StatusOr<v1::Run> Client::CreateRun(const std::string& preset, const v1::RunConfig& config,
                                          const std::map<std::string, std::string>& overrides,
                                          bool start) {
  v1::CreateRunRequest request;
  request.set_preset(preset);
  *request.mutable_config() = config;
  request.mutable_overrides()->insert(overrides.begin(), overrides.end());
  request.set_start(start);
  v1::CreateRunResponse response;
  RETURN_IF_ERROR(FromGrpc(training_->CreateRun(NewContext().get(), request, &response)));
  return response.run();
}

// The run-returning calls that take only a run id.
#define CADP_RUN_CALL(Method)                                                             \
  absl::StatusOr<v1::Run> Client::Method(const std::string& run_id) {                     \
    v1::Method##Request request;                                                          \
    request.set_run_id(run_id);                                                           \
    v1::Method##Response response;                                                        \
    RETURN_IF_ERROR(FromGrpc(training_->Method(NewContext().get(), request, &response))); \
    return response.run();                                                                \
  }
CADP_RUN_CALL(GetRun)
CADP_RUN_CALL(StartRun)
CADP_RUN_CALL(PauseRun)
CADP_RUN_CALL(ResumeRun)
CADP_RUN_CALL(StopRun)
#undef CADP_RUN_CALL

absl::StatusOr<std::vector<v1::Run>> Client::ListRuns() {
  v1::ListRunsResponse response;
  RETURN_IF_ERROR(
      FromGrpc(training_->ListRuns(NewContext().get(), v1::ListRunsRequest(), &response)));
  return std::vector<v1::Run>(response.runs().begin(), response.runs().end());
}

absl::StatusOr<v1::Run> Client::SetPhase(const std::string& run_id, v1::Phase phase) {
  v1::SetPhaseRequest request;
  request.set_run_id(run_id);
  request.set_phase(phase);
  v1::SetPhaseResponse response;
  RETURN_IF_ERROR(FromGrpc(training_->SetPhase(NewContext().get(), request, &response)));
  return response.run();
}

RunEventStream::RunEventStream(std::unique_ptr<grpc::ClientContext> context,
                               std::unique_ptr<grpc::ClientReader<v1::RunEvent>> reader)
    : context_(std::move(context)), reader_(std::move(reader)) {}

RunEventStream::~RunEventStream() { Finish().IgnoreError(); }

bool RunEventStream::Next(v1::RunEvent* event) {
  if (finished_ || ended_) return false;
  ended_ = !reader_->Read(event);
  return !ended_;
}

void RunEventStream::Cancel() {
  absl::MutexLock lock(&mu_);
  cancelled_ = true;
  context_->TryCancel();
}

absl::Status RunEventStream::Finish() {
  if (finished_) return status_;
  // Finish waits for the server to close the stream: cancel one the caller stopped reading.
  if (!ended_) Cancel();
  const grpc::Status s = reader_->Finish();
  finished_ = true;
  absl::MutexLock lock(&mu_);
  status_ =
      cancelled_ && s.error_code() == grpc::StatusCode::CANCELLED ? absl::OkStatus() : FromGrpc(s);
  return status_;
}

absl::StatusOr<std::unique_ptr<RunEventStream>> Client::WatchRun(const std::string& run_id,
                                                                 bool from_start,
                                                                 absl::Duration timeout) {
  v1::WatchRunRequest request;
  request.set_run_id(run_id);
  request.set_from_start(from_start);
  std::unique_ptr<grpc::ClientContext> context = NewContext(timeout);
  std::unique_ptr<grpc::ClientReader<v1::RunEvent>> reader =
      training_->WatchRun(context.get(), request);
  return std::make_unique<RunEventStream>(std::move(context), std::move(reader));
}

absl::Status Client::WatchRun(const std::string& run_id, bool from_start,
                              const std::function<bool(const v1::RunEvent&)>& on_event,
                              absl::Duration timeout) {
  ASSIGN_OR_RETURN(std::unique_ptr<RunEventStream> stream, WatchRun(run_id, from_start, timeout));
  v1::RunEvent event;
  while (stream->Next(&event)) {
    if (!on_event(event)) {
      stream->Cancel();
      break;
    }
  }
  return stream->Finish();
}

absl::StatusOr<std::vector<v1::EvaluationResult>> Client::Evaluate(
    const std::string& run_id, const std::vector<v1::ExecutionMode>& modes, int episodes,
    bool record, absl::Duration timeout) {
  v1::EvaluateRequest request;
  request.set_run_id(run_id);
  for (v1::ExecutionMode m : modes) request.add_modes(m);
  request.set_episodes(episodes);
  request.set_record(record);
  v1::EvaluateResponse response;
  RETURN_IF_ERROR(FromGrpc(training_->Evaluate(NewContext(timeout).get(), request, &response)));
  return std::vector<v1::EvaluationResult>(response.results().begin(), response.results().end());
}

absl::StatusOr<std::vector<v1::MetricPoint>> Client::GetMetrics(const std::string& run_id,
                                                                int64_t since_t_env, int limit) {
  v1::GetMetricsRequest request;
  request.set_run_id(run_id);
  request.set_since_t_env(since_t_env);
  request.set_limit(limit);
  v1::GetMetricsResponse response;
  RETURN_IF_ERROR(FromGrpc(training_->GetMetrics(NewContext().get(), request, &response)));
  return std::vector<v1::MetricPoint>(response.points().begin(), response.points().end());
}

absl::StatusOr<v1::CheckpointSaved> Client::SaveCheckpoint(const std::string& run_id) {
  v1::SaveCheckpointRequest request;
  request.set_run_id(run_id);
  v1::SaveCheckpointResponse response;
  RETURN_IF_ERROR(FromGrpc(training_->SaveCheckpoint(NewContext().get(), request, &response)));
  return response.checkpoint();
}

absl::StatusOr<v1::Run> Client::RestoreRun(const std::string& run_id, int64_t t_env) {
  v1::RestoreRunRequest request;
  request.set_run_id(run_id);
  request.set_t_env(t_env);
  v1::RestoreRunResponse response;
  RETURN_IF_ERROR(FromGrpc(training_->RestoreRun(NewContext().get(), request, &response)));
  return response.run();
}

absl::Status Client::DeleteRun(const std::string& run_id) {
  v1::DeleteRunRequest request;
  request.set_run_id(run_id);
  v1::DeleteRunResponse response;
  return FromGrpc(training_->DeleteRun(NewContext().get(), request, &response));
}

// ---- PolicyService ----

namespace {

void SetActOptions(const ActOptions& options, v1::ActRequest* request) {
  request->set_mode(options.mode);
  request->set_epsilon(options.epsilon);
  request->set_step_environments(options.step_environments);
  request->set_action_selection(options.selection);
  request->set_return_q_values(options.return_q_values);
  request->set_return_action_probs(options.return_action_probs);
  request->set_return_attention(options.return_attention);
}

absl::StatusOr<Attention> DecodeAttention(const v1::Tensor& tensor) {
  if (tensor.shape_size() != 4) {
    return absl::InternalError("server sent attention that is not [B, H, N, N]");
  }
  Attention out;
  out.envs = static_cast<int>(tensor.shape(0));
  out.heads = static_cast<int>(tensor.shape(1));
  out.n_agents = static_cast<int>(tensor.shape(2));
  ASSIGN_OR_RETURN(
      out.values,
      DecodeFloatTensor(tensor, {out.envs, out.heads, out.n_agents, out.n_agents}, "attention"));
  return out;
}

}  // namespace

absl::StatusOr<ActResult> DecodeAct(const v1::ActResponse& response, bool stepped) {
  ActResult out;
  out.actions.assign(response.actions().begin(), response.actions().end());
  if (response.has_q_values()) {
    const v1::Tensor& q = response.q_values();
    if (q.shape_size() != 3) return absl::InternalError("server sent q_values that are not 3-D");
    out.envs = static_cast<int>(q.shape(0));
    out.n_agents = static_cast<int>(q.shape(1));
    out.n_actions = static_cast<int>(q.shape(2));
    ASSIGN_OR_RETURN(out.q_values, DecodeFloatTensor(q, {-1, -1, -1}, "q_values"));
  }
  if (response.has_action_probs()) {
    const v1::Tensor& p = response.action_probs();
    if (p.shape_size() != 3) {
      return absl::InternalError("server sent action_probs that are not 3-D");
    }
    out.envs = static_cast<int>(p.shape(0));
    out.n_agents = static_cast<int>(p.shape(1));
    out.n_actions = static_cast<int>(p.shape(2));
    ASSIGN_OR_RETURN(out.action_probs, DecodeFloatTensor(p, {-1, -1, -1}, "action_probs"));
  }
  if (response.has_attention()) {
    ASSIGN_OR_RETURN(Attention att, DecodeAttention(response.attention()));
    out.envs = att.envs;
    out.n_agents = att.n_agents;
    out.heads = att.heads;
    out.attention = std::move(att.values);
  }
  if (stepped) {
    ASSIGN_OR_RETURN(out.batch, DecodeBatch(response.batch()));
    out.stepped = true;
    out.envs = static_cast<int>(out.batch.env_ids.size());
    out.n_agents = out.batch.n_agents;
    out.n_actions = out.batch.n_actions;
  }
  return out;
}

absl::StatusOr<ActResult> Client::Act(const std::string& run_id,
                                      const std::vector<std::string>& env_ids,
                                      const ActOptions& options) {
  v1::ActRequest request;
  request.set_run_id(run_id);
  request.mutable_env_ids()->Assign(env_ids.begin(), env_ids.end());
  SetActOptions(options, &request);
  v1::ActResponse response;
  RETURN_IF_ERROR(FromGrpc(policy_->Act(NewContext().get(), request, &response)));
  ASSIGN_OR_RETURN(ActResult out, DecodeAct(response, options.step_environments));
  out.envs = static_cast<int>(env_ids.size());
  if (out.n_agents == 0 && !env_ids.empty()) {
    out.n_agents = static_cast<int>(out.actions.size() / env_ids.size());
  }
  return out;
}

absl::StatusOr<ActResult> Client::ActSession(const std::string& run_id,
                                             const std::string& session_id,
                                             absl::Span<const float> observations, int envs,
                                             int n_agents, absl::Span<const uint8_t> avail_actions,
                                             bool reset, const ActOptions& options) {
  if (envs <= 0 || n_agents <= 0 || observations.size() % (static_cast<size_t>(envs) * n_agents)) {
    return absl::InvalidArgumentError(absl::StrCat("ActSession: ", observations.size(),
                                                   " observation values do not split into ", envs,
                                                   " environments of ", n_agents, " agents"));
  }
  const int64_t rows = static_cast<int64_t>(envs) * n_agents;
  v1::ActRequest request;
  request.set_run_id(run_id);
  request.set_session_id(session_id);
  EncodeTensor(observations, {envs, n_agents, static_cast<int64_t>(observations.size()) / rows},
               v1::TENSOR_ENCODING_BYTES, request.mutable_observations());
  if (!avail_actions.empty()) {
    if (avail_actions.size() % rows != 0) {
      return absl::InvalidArgumentError("ActSession: avail_actions is not [envs, n_agents, A]");
    }
    EncodeTensor(avail_actions, {envs, n_agents, static_cast<int64_t>(avail_actions.size()) / rows},
                 v1::TENSOR_ENCODING_BYTES, request.mutable_avail_actions());
  }
  request.set_reset(reset);
  SetActOptions(options, &request);
  request.set_step_environments(false);
  v1::ActResponse response;
  RETURN_IF_ERROR(FromGrpc(policy_->Act(NewContext().get(), request, &response)));
  ASSIGN_OR_RETURN(ActResult out, DecodeAct(response, false));
  out.envs = envs;
  out.n_agents = n_agents;
  return out;
}

absl::StatusOr<Attention> Client::GetAttention(const std::string& run_id,
                                               const std::vector<std::string>& env_ids,
                                               v1::ExecutionMode mode) {
  v1::GetAttentionRequest request;
  request.set_run_id(run_id);
  request.set_mode(mode);
  request.mutable_env_ids()->Assign(env_ids.begin(), env_ids.end());
  v1::GetAttentionResponse response;
  RETURN_IF_ERROR(FromGrpc(policy_->GetAttention(NewContext().get(), request, &response)));
  return DecodeAttention(response.attention());
}

absl::StatusOr<Attention> Client::GetSessionAttention(const std::string& run_id,
                                                      const std::string& session_id,
                                                      absl::Span<const float> observations,
                                                      int envs, int n_agents,
                                                      v1::ExecutionMode mode) {
  if (envs <= 0 || n_agents <= 0 || observations.size() % (static_cast<size_t>(envs) * n_agents)) {
    return absl::InvalidArgumentError("GetSessionAttention: observations are not [envs, N, O]");
  }
  v1::GetAttentionRequest request;
  request.set_run_id(run_id);
  request.set_mode(mode);
  request.set_session_id(session_id);
  EncodeTensor(
      observations,
      {envs, n_agents,
       static_cast<int64_t>(observations.size()) / (static_cast<int64_t>(envs) * n_agents)},
      v1::TENSOR_ENCODING_BYTES, request.mutable_observations());
  v1::GetAttentionResponse response;
  RETURN_IF_ERROR(FromGrpc(policy_->GetAttention(NewContext().get(), request, &response)));
  return DecodeAttention(response.attention());
}

absl::Status Client::CloseSession(const std::string& run_id, const std::string& session_id) {
  v1::CloseSessionRequest request;
  request.set_run_id(run_id);
  request.set_session_id(session_id);
  v1::CloseSessionResponse response;
  return FromGrpc(policy_->CloseSession(NewContext().get(), request, &response));
}

absl::StatusOr<ExportedPolicy> Client::ExportPolicy(const std::string& run_id) {
  v1::ExportPolicyRequest request;
  request.set_run_id(run_id);
  v1::ExportPolicyResponse response;
  RETURN_IF_ERROR(FromGrpc(policy_->ExportPolicy(NewContext().get(), request, &response)));
  ExportedPolicy out;
  for (const v1::NamedTensor& t : response.tensors()) {
    ExportedPolicy::Tensor tensor;
    tensor.name = t.name();
    tensor.shape.assign(t.tensor().shape().begin(), t.tensor().shape().end());
    std::vector<int64_t> any(tensor.shape.size(), -1);
    ASSIGN_OR_RETURN(tensor.data, DecodeFloatTensor(t.tensor(), any, t.name()));
    out.tensors.push_back(std::move(tensor));
  }
  out.layout = response.input_layout();
  out.t_env = response.t_env();
  return out;
}

absl::StatusOr<EnvBatch> DecodeBatch(const v1::EnvironmentBatch& batch) {
  EnvBatch out;
  out.env_ids.assign(batch.env_ids().begin(), batch.env_ids().end());
  const int64_t b = out.env_ids.size();
  if (batch.observations().shape_size() != 3 || batch.avail_actions().shape_size() != 3 ||
      batch.state().shape_size() != 2) {
    return absl::InternalError("server sent a batch with malformed tensor shapes");
  }
  out.n_agents = static_cast<int>(batch.observations().shape(1));
  out.obs_size = static_cast<int>(batch.observations().shape(2));
  out.state_size = static_cast<int>(batch.state().shape(1));
  out.n_actions = static_cast<int>(batch.avail_actions().shape(2));
  ASSIGN_OR_RETURN(
      out.observations,
      DecodeFloatTensor(batch.observations(), {b, out.n_agents, out.obs_size}, "observations"));
  ASSIGN_OR_RETURN(out.state, DecodeFloatTensor(batch.state(), {b, out.state_size}, "state"));
  ASSIGN_OR_RETURN(
      out.avail_actions,
      DecodeMaskTensor(batch.avail_actions(), {b, out.n_agents, out.n_actions}, "avail_actions"));
  out.rewards.assign(batch.rewards().begin(), batch.rewards().end());
  out.terminated.assign(batch.terminated().begin(), batch.terminated().end());
  out.truncated.assign(batch.truncated().begin(), batch.truncated().end());
  out.infos.assign(batch.infos().begin(), batch.infos().end());
  return out;
}

}  // namespace cadp
