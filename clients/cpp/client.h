// cadp::Client: a typed C++ wrapper over the cadp.v1 gRPC services.
//
// Every call carries a deadline (the client's timeout) and returns absl::Status / absl::StatusOr
// with the server's gRPC code and message. Tensors come back decoded into flat row-major vectors
// with their shapes.
//
// Thread-safety: safe for concurrent use (gRPC stubs and channels are).
//
// Example:
//   cadp::Client client("127.0.0.1:50051");
//   ASSIGN_OR_RETURN(auto created, client.CreateEnvironments("matrix/penalty", 2, /*seed=*/1));
//   ASSIGN_OR_RETURN(cadp::EnvBatch batch, client.ResetEnvironments(created.env_ids));
//   ASSIGN_OR_RETURN(batch, client.StepEnvironments(created.env_ids, {0, 0, 2, 2}));
#ifndef CADP_CLIENTS_CPP_CLIENT_H_
#define CADP_CLIENTS_CPP_CLIENT_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "cadp/v1/environment.grpc.pb.h"
#include "cadp/v1/policy.grpc.pb.h"
#include "cadp/v1/training.grpc.pb.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/channel.h"

namespace cadp {

// B environments after a reset or a step, decoded.
struct EnvBatch {
  std::vector<std::string> env_ids;
  int n_agents = 0, obs_size = 0, state_size = 0, n_actions = 0;
  std::vector<float> observations;     // [B, N, obs_size]
  std::vector<float> state;            // [B, state_size]
  std::vector<uint8_t> avail_actions;  // [B, N, n_actions]
  std::vector<float> rewards;          // [B]
  std::vector<bool> terminated, truncated;
  std::vector<v1::StepInfo> infos;

  bool done(size_t i) const { return terminated[i] || truncated[i]; }
};

struct CreatedEnvironments {
  std::vector<std::string> env_ids;
  v1::EnvironmentSpec spec;
};

class Client {
 public:
  // Connects lazily to `address` (host:port); `timeout` is every call's deadline.
  explicit Client(const std::string& address, absl::Duration timeout = absl::Seconds(10));

  // "SERVING", "NOT_SERVING", ... of the server (empty service) or one service.
  absl::StatusOr<std::string> Health(const std::string& service = "");

  absl::StatusOr<std::vector<v1::Scenario>> ListScenarios(const std::string& prefix = "");
  // One scenario by exact name; NOT_FOUND if unknown.
  absl::StatusOr<v1::Scenario> GetScenario(const std::string& name);

  absl::StatusOr<CreatedEnvironments> CreateEnvironments(
      const std::string& scenario, int count = 1, uint64_t seed = 0,
      const std::map<std::string, std::string>& options = {}, bool record_frames = false);
  absl::StatusOr<EnvBatch> ResetEnvironments(const std::vector<std::string>& env_ids,
                                             const std::vector<uint64_t>& seeds = {});
  // `actions`: one per agent per environment, env-major.
  absl::StatusOr<EnvBatch> StepEnvironments(const std::vector<std::string>& env_ids,
                                            const std::vector<int32_t>& actions);
  absl::StatusOr<v1::GetEnvironmentStatsResponse> GetEnvironmentStats(
      const std::vector<std::string>& env_ids = {});
  absl::StatusOr<v1::GetFramesResponse> GetFrames(const std::string& env_id);
  absl::Status CloseEnvironments(const std::vector<std::string>& env_ids);

  // The raw stubs, for calls this wrapper does not cover yet.
  v1::EnvironmentService::Stub& environment_stub() { return *environment_; }
  v1::PolicyService::Stub& policy_stub() { return *policy_; }
  v1::TrainingService::Stub& training_stub() { return *training_; }
  // A context with this client's deadline.
  std::unique_ptr<grpc::ClientContext> NewContext() const;

 private:
  absl::Duration timeout_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::EnvironmentService::Stub> environment_;
  std::unique_ptr<v1::PolicyService::Stub> policy_;
  std::unique_ptr<v1::TrainingService::Stub> training_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

// Decodes an EnvironmentBatch message.
absl::StatusOr<EnvBatch> DecodeBatch(const v1::EnvironmentBatch& batch);

}  // namespace cadp

#endif  // CADP_CLIENTS_CPP_CLIENT_H_
