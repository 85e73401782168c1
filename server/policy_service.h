// PolicyServiceImpl: cadp.v1.PolicyService - act with a run's current weights on server-owned
// environments or on client-supplied observations, fetch attention, export the decentralized
// network.
//
// The service decodes requests, reads environments from the pool, and encodes replies; acting
// itself and the recurrent state it keeps between calls (per run, environment or session, and
// mode; sessions expire after `session_ttl`, at most `max_sessions` at once) are
// core/runtime/acting_sessions.h's. Acting reads the run's immutable Policy snapshot (design
// section 4). An environment's state goes when the environment is closed or its run deleted.
//
// Thread-safety: safe for concurrent use.
#ifndef CADP_SERVER_POLICY_SERVICE_H_
#define CADP_SERVER_POLICY_SERVICE_H_

#include <atomic>

#include "absl/time/time.h"
#include "cadp/v1/policy.grpc.pb.h"
#include "core/runtime/acting_sessions.h"
#include "server/environment_pool.h"
#include "server/run_manager.h"

namespace cadp {

class PolicyServiceImpl final : public v1::PolicyService::CallbackService {
 public:
  PolicyServiceImpl(RunManager* runs, EnvironmentPool* pool, const std::atomic<bool>* draining,
                    absl::Duration session_ttl, int max_sessions);

  grpc::ServerUnaryReactor* Act(grpc::CallbackServerContext* ctx, const v1::ActRequest* request,
                                v1::ActResponse* response) override;
  grpc::ServerUnaryReactor* GetAttention(grpc::CallbackServerContext* ctx,
                                         const v1::GetAttentionRequest* request,
                                         v1::GetAttentionResponse* response) override;
  grpc::ServerUnaryReactor* CloseSession(grpc::CallbackServerContext* ctx,
                                         const v1::CloseSessionRequest* request,
                                         v1::CloseSessionResponse* response) override;
  grpc::ServerUnaryReactor* ExportPolicy(grpc::CallbackServerContext* ctx,
                                         const v1::ExportPolicyRequest* request,
                                         v1::ExportPolicyResponse* response) override;

 private:
  struct Decoded;
  // The run's snapshot and the request as ActingSessions takes it.
  absl::StatusOr<Decoded> Decode(const std::string& run_id, v1::ExecutionMode mode,
                                 const google::protobuf::RepeatedPtrField<std::string>& env_ids,
                                 const std::string& session_id, const v1::Tensor& observations,
                                 const v1::Tensor* avail_actions);
  // Session limit errors name the server flags that set them.
  absl::Status NameFlags(absl::Status status) const;

  RunManager* runs_;
  EnvironmentPool* pool_;
  const std::atomic<bool>* draining_;
  const absl::Duration session_ttl_;
  const int max_sessions_;
  ActingSessions sessions_;
};

}  // namespace cadp

#endif  // CADP_SERVER_POLICY_SERVICE_H_
