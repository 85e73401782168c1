#include "clients/cpp/client.h"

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

}  // namespace

Client::Client(const std::string& address, absl::Duration timeout) : timeout_(timeout) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  channel_ = grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
  environment_ = v1::EnvironmentService::NewStub(channel_);
  policy_ = v1::PolicyService::NewStub(channel_);
  training_ = v1::TrainingService::NewStub(channel_);
  health_ = grpc::health::v1::Health::NewStub(channel_);
}

std::unique_ptr<grpc::ClientContext> Client::NewContext() const {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(absl::ToChronoTime(absl::Now() + timeout_));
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
