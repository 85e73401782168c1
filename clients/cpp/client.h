// cadp::Client: a typed C++ wrapper over the cadp.v1 gRPC services.
//
// Every unary call carries a deadline (the client's timeout; Evaluate has its own, longer one)
// and returns absl::Status / absl::StatusOr with the server's gRPC code and message. Tensors come
// back decoded into flat row-major vectors with their shapes. WatchRun is a stream with no
// deadline by default, cancellable from any thread.
//
// Thread-safety: safe for concurrent use (gRPC stubs and channels are); one RunEventStream
// must be read by one thread at a time (Cancel may come from any thread).
//
// Example:
//   cadp::Client client("127.0.0.1:50051");
//   ASSIGN_OR_RETURN(auto created, client.CreateEnvironments("matrix/penalty", 2, /*seed=*/1));
//   ASSIGN_OR_RETURN(cadp::EnvBatch batch, client.ResetEnvironments(created.env_ids));
//   ASSIGN_OR_RETURN(batch, client.StepEnvironments(created.env_ids, {0, 0, 2, 2}));
//
//   ASSIGN_OR_RETURN(cadp::v1::Run run,
//                    client.CreateRun("qmix_cadp", {}, {{"scenario", "combat/3m"},
//                                                       {"t_max", "20000"}}, /*start=*/true));
//   RETURN_IF_ERROR(client.WatchRun(run.run_id(), /*from_start=*/true,
//                                   [](const cadp::v1::RunEvent& e) { return true; }));
//   ASSIGN_OR_RETURN(cadp::ActResult act,
//                    client.Act(run.run_id(), env_ids, {.step_environments = true}));
#ifndef CADP_CLIENTS_CPP_CLIENT_H_
#define CADP_CLIENTS_CPP_CLIENT_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "cadp/v1/environment.grpc.pb.h"
#include "cadp/v1/policy.grpc.pb.h"
#include "cadp/v1/training.grpc.pb.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/channel.h"
#include "grpcpp/client_context.h"
#include "grpcpp/security/credentials.h"
#include "grpcpp/support/sync_stream.h"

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

// How PolicyService.Act chooses and what it returns besides the actions.
struct ActOptions {
  // CENTRALIZED = CADP(C), DECENTRALIZED = CADP(D) (UNSPECIFIED acts decentralized).
  v1::ExecutionMode mode = v1::EXECUTION_MODE_DECENTRALIZED;
  // UNSPECIFIED: epsilon-greedy (with epsilon) for Q-values, sampling for logits.
  v1::ActionSelection selection = v1::ACTION_SELECTION_UNSPECIFIED;
  // Probability of a uniformly random available action per agent (0 = greedy).
  float epsilon = 0.0f;
  // With environment ids: step the environments with the chosen actions in the same call.
  bool step_environments = false;
  bool return_q_values = false;
  bool return_action_probs = false;  // the distribution the actions were drawn from
  bool return_attention = false;
};

// One Act reply, decoded.
struct ActResult {
  int envs = 0, n_agents = 0, n_actions = 0, heads = 0;
  std::vector<int32_t> actions;     // [B * N], env-major
  std::vector<float> q_values;      // [B, N, n_actions] when requested, else empty
  std::vector<float> action_probs;  // [B, N, n_actions] when requested, else empty
  std::vector<float> attention;     // [B, heads, N, N] when requested (CADP agents), else empty
  bool stepped = false;             // `batch` holds the environments after the step
  EnvBatch batch;
};

// Confidence matrices [B, H, N, N] (row i of head h: agent i's confidence over the agents).
struct Attention {
  int envs = 0, heads = 0, n_agents = 0;
  std::vector<float> values;
  float at(int b, int h, int i, int j) const {
    return values[((static_cast<size_t>(b) * heads + h) * n_agents + i) * n_agents + j];
  }
};

// A decentralized policy as ExportPolicy returns it (and as a policy file stores it).
struct ExportedPolicy {
  struct Tensor {
    std::string name;  // PyTorch state_dict name, e.g. "fc1.weight"
    std::vector<int64_t> shape;
    std::vector<float> data;  // row-major
  };
  std::vector<Tensor> tensors;  // in state_dict order
  v1::PolicyInputLayout layout;
  int64_t t_env = 0;  // the learner's t_env of the weights
};

// A server stream of a run's events (Client::WatchRun). Not copyable.
//
// Example:
//   ASSIGN_OR_RETURN(auto stream, client.WatchRun(run_id, /*from_start=*/true));
//   v1::RunEvent event;
//   while (stream->Next(&event)) { ... }
//   RETURN_IF_ERROR(stream->Finish());
class RunEventStream {
 public:
  RunEventStream(std::unique_ptr<grpc::ClientContext> context,
                 std::unique_ptr<grpc::ClientReader<v1::RunEvent>> reader);
  RunEventStream(const RunEventStream&) = delete;
  RunEventStream& operator=(const RunEventStream&) = delete;
  ~RunEventStream();

  // The next event; false when the stream has ended (the run finished, the deadline passed, the
  // stream was cancelled or broke): Finish() then says which.
  bool Next(v1::RunEvent* event);
  // Ends the stream (cancelling it if still open) and returns its status: OK when the server
  // closed it (the run finished) or Cancel() was called, else the gRPC error.
  absl::Status Finish();
  // Cancels the stream; a blocked Next() returns false. Safe from any thread.
  void Cancel();

 private:
  std::unique_ptr<grpc::ClientContext> context_;
  std::unique_ptr<grpc::ClientReader<v1::RunEvent>> reader_;
  absl::Mutex mu_;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool ended_ = false;     // Read returned false
  bool finished_ = false;  // Finish ran
  absl::Status status_;
};

// How a Client connects and authenticates (docs/api.md, Security).
struct ClientOptions {
  // Every call's deadline (Evaluate and WatchRun take their own).
  absl::Duration timeout = absl::Seconds(10);
  // PEM CA certificate(s) that signed the server's certificate: connects over TLS when set.
  std::string tls_ca_file;
  // PEM client certificate and key, for a server with mutual TLS (--tls_client_ca).
  std::string tls_cert_file;
  std::string tls_key_file;
  // Sent as `authorization: Bearer <token>` with every call; empty: the CADP_TOKEN environment
  // variable's value, if any.
  std::string token;
};

class Client {
 public:
  // Connects lazily to `address` (host:port) without TLS, with CADP_TOKEN's token if that is
  // set; `timeout` is every call's deadline.
  explicit Client(const std::string& address, absl::Duration timeout = absl::Seconds(10));
  // Connects lazily to `address` with `options` (TLS files are read here). NOT_FOUND for a TLS
  // file that cannot be read, INVALID_ARGUMENT for a client certificate without its key (or the
  // reverse) or without a CA file.
  //
  // Example:
  //   cadp::ClientOptions options;
  //   options.tls_ca_file = "ca.pem";
  //   options.token = "3f9c...";  // or CADP_TOKEN
  //   ASSIGN_OR_RETURN(std::unique_ptr<cadp::Client> client,
  //                    cadp::Client::Create("cadp.example.org:50051", options));
  static absl::StatusOr<std::unique_ptr<Client>> Create(const std::string& address,
                                                        const ClientOptions& options);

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

  // ---- TrainingService ----

  absl::StatusOr<std::vector<v1::Preset>> ListPresets();
  // A run from `preset`, with `config` (a partial RunConfig) merged over it and then `overrides`
  // (field path -> value, e.g. {"scenario", "combat/3m"}, {"learner.batch_size", "4"}); started
  // at once with `start`. NOT_FOUND for an unknown preset or scenario, INVALID_ARGUMENT naming a
  // bad field, RESOURCE_EXHAUSTED over the server's --max_runs.
  absl::StatusOr<v1::Run> CreateRun(const std::string& preset, const v1::RunConfig& config = {},
                                    const std::map<std::string, std::string>& overrides = {},
                                    bool start = false);
  absl::StatusOr<v1::Run> GetRun(const std::string& run_id);
  // Oldest first.
  absl::StatusOr<std::vector<v1::Run>> ListRuns();
  absl::StatusOr<v1::Run> StartRun(const std::string& run_id);
  absl::StatusOr<v1::Run> PauseRun(const std::string& run_id);
  absl::StatusOr<v1::Run> ResumeRun(const std::string& run_id);
  absl::StatusOr<v1::Run> StopRun(const std::string& run_id);
  // From now on; the schedule no longer changes a manually set phase.
  absl::StatusOr<v1::Run> SetPhase(const std::string& run_id, v1::Phase phase);
  // The run's events, replaying its past ones first with `from_start`. `timeout` bounds the whole
  // stream (infinite by default: it ends when the run finishes or on Cancel()).
  absl::StatusOr<std::unique_ptr<RunEventStream>> WatchRun(
      const std::string& run_id, bool from_start = false,
      absl::Duration timeout = absl::InfiniteDuration());
  // The same as a callback: `on_event` returns false to stop watching (the call then returns OK).
  absl::Status WatchRun(const std::string& run_id, bool from_start,
                        const std::function<bool(const v1::RunEvent&)>& on_event,
                        absl::Duration timeout = absl::InfiniteDuration());
  // Greedy test episodes per mode (`modes` empty = both for CADP agents); `episodes` 0 = the
  // run's evaluation.test_episodes. Evaluation takes as long as its episodes, so this call has
  // its own deadline, `timeout`.
  absl::StatusOr<std::vector<v1::EvaluationResult>> Evaluate(
      const std::string& run_id, const std::vector<v1::ExecutionMode>& modes = {}, int episodes = 0,
      bool record = false, absl::Duration timeout = absl::Minutes(10));
  // Records with t_env >= since_t_env, the newest `limit` (0 = all).
  absl::StatusOr<std::vector<v1::MetricPoint>> GetMetrics(const std::string& run_id,
                                                          int64_t since_t_env = 0, int limit = 0);
  absl::StatusOr<v1::CheckpointSaved> SaveCheckpoint(const std::string& run_id);
  // The checkpoint at `t_env` (0 = the latest) into a paused or stopped run.
  absl::StatusOr<v1::Run> RestoreRun(const std::string& run_id, int64_t t_env = 0);
  absl::Status DeleteRun(const std::string& run_id);

  // ---- PolicyService ----

  // Acts in server-owned environments (their current observations and masks).
  absl::StatusOr<ActResult> Act(const std::string& run_id, const std::vector<std::string>& env_ids,
                                const ActOptions& options = {});
  // Acts on client-supplied observations [envs, n_agents, obs_size] (flat, row-major) in
  // session `session_id`, which owns the recurrent state; `reset` starts a new episode.
  // `avail_actions` [envs, n_agents, n_actions] 0/1, or empty for all actions available.
  // step_environments does not apply.
  absl::StatusOr<ActResult> ActSession(const std::string& run_id, const std::string& session_id,
                                       absl::Span<const float> observations, int envs, int n_agents,
                                       absl::Span<const uint8_t> avail_actions = {},
                                       bool reset = false, const ActOptions& options = {});
  // Confidence matrices for the environments' current inputs, without advancing the state.
  absl::StatusOr<Attention> GetAttention(const std::string& run_id,
                                         const std::vector<std::string>& env_ids,
                                         v1::ExecutionMode mode);
  // The same for a session's observations [envs, n_agents, obs_size].
  absl::StatusOr<Attention> GetSessionAttention(const std::string& run_id,
                                                const std::string& session_id,
                                                absl::Span<const float> observations, int envs,
                                                int n_agents, v1::ExecutionMode mode);
  absl::Status CloseSession(const std::string& run_id, const std::string& session_id);
  // The decentralized network's tensors and input layout (FAILED_PRECONDITION before the first
  // learner step). WritePolicyFile (policy_file.h) saves it.
  absl::StatusOr<ExportedPolicy> ExportPolicy(const std::string& run_id);

  // The raw stubs, for calls this wrapper does not cover yet.
  v1::EnvironmentService::Stub& environment_stub() { return *environment_; }
  v1::PolicyService::Stub& policy_stub() { return *policy_; }
  v1::TrainingService::Stub& training_stub() { return *training_; }
  // A context with this client's deadline, or with `timeout` (none when infinite).
  std::unique_ptr<grpc::ClientContext> NewContext() const;
  std::unique_ptr<grpc::ClientContext> NewContext(absl::Duration timeout) const;

 private:
  Client(const std::string& address, const ClientOptions& options,
         std::shared_ptr<grpc::ChannelCredentials> credentials);

  absl::Duration timeout_;
  std::string authorization_;  // "Bearer <token>", or empty
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::EnvironmentService::Stub> environment_;
  std::unique_ptr<v1::PolicyService::Stub> policy_;
  std::unique_ptr<v1::TrainingService::Stub> training_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

// Decodes an EnvironmentBatch message.
absl::StatusOr<EnvBatch> DecodeBatch(const v1::EnvironmentBatch& batch);
// Decodes an ActResponse (`stepped`: whether it carries the stepped batch).
absl::StatusOr<ActResult> DecodeAct(const v1::ActResponse& response, bool stepped);

}  // namespace cadp

#endif  // CADP_CLIENTS_CPP_CLIENT_H_
