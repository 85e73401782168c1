// PolicyServiceImpl: cadp.v1.PolicyService - act with a run's current weights on server-owned
// environments or on client-supplied observations, fetch attention, export the decentralized
// network.
//
// Acting reads the run's immutable Policy snapshot (design section 4). Recurrent state and last
// actions live here, per (run, environment or session, mode); an environment's state restarts
// when the environment is reset, a session's when the request says `reset`. Sessions idle longer
// than `session_ttl` expire (NOT_FOUND afterwards); at most `max_sessions` are open at once
// (RESOURCE_EXHAUSTED beyond). An environment's state goes when the environment is closed or its
// run deleted.
//
// Thread-safety: safe for concurrent use; calls on one (run, env/session, mode) are serialized.
#ifndef CADP_SERVER_POLICY_SERVICE_H_
#define CADP_SERVER_POLICY_SERVICE_H_

#include <atomic>
#include <map>
#include <memory>
#include <string>

#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "cadp/v1/policy.grpc.pb.h"
#include "core/util/rng.h"
#include "server/environment_pool.h"
#include "server/run_manager.h"

namespace cadp {

class PolicyServiceImpl final : public v1::PolicyService::CallbackService {
 public:
  PolicyServiceImpl(RunManager* runs, EnvironmentPool* pool, const std::atomic<bool>* draining,
                    absl::Duration session_ttl, int max_sessions)
      : runs_(runs),
        pool_(pool),
        draining_(draining),
        session_ttl_(session_ttl),
        max_sessions_(max_sessions) {}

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

  // Recurrent state of one (run, env or session, mode).
  struct ActorState {
    absl::Mutex mu;
    std::vector<float> hidden;          // [B*N*H]
    std::vector<int32_t> last_actions;  // [B*N], -1 at an episode's start
    std::vector<uint64_t> resets;       // per env: the reset count the state belongs to
    absl::Time last_used;
    bool session = false;
    std::string run_id, env_id;  // env_id empty for a session
  };

 private:
  struct ActInput;
  absl::Status DoAct(const v1::ActRequest& request, bool update_state, v1::ActResponse* response,
                     std::vector<float>* confidence_out);
  // The state under `key`; with `create`, a new one for run_id and env_id (empty: a session) when
  // none exists. RESOURCE_EXHAUSTED for a new session past max_sessions.
  absl::StatusOr<std::shared_ptr<ActorState>> State(const std::string& key, bool create,
                                                    const std::string& run_id = "",
                                                    const std::string& env_id = "");
  // Drops expired sessions and the states of closed environments and deleted runs.
  void Sweep();

  RunManager* runs_;
  EnvironmentPool* pool_;
  const std::atomic<bool>* draining_;
  const absl::Duration session_ttl_;
  const int max_sessions_;
  absl::Mutex mu_;
  absl::Time last_sweep_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  std::map<std::string, std::shared_ptr<ActorState>> states_ ABSL_GUARDED_BY(mu_);
  Rng rng_ ABSL_GUARDED_BY(mu_){0x5eed};
};

}  // namespace cadp

#endif  // CADP_SERVER_POLICY_SERVICE_H_
