// PolicyService and TrainingService as registered placeholders: every method answers
// UNIMPLEMENTED with a message that names what is not built yet, so clients and `buf curl` see
// the whole v1 surface through reflection today. The learning-engine issue (runs, presets) and
// the train-and-act issue replace these classes with the real services.
#ifndef CADP_SERVER_PENDING_SERVICES_H_
#define CADP_SERVER_PENDING_SERVICES_H_

#include "cadp/v1/policy.grpc.pb.h"
#include "cadp/v1/training.grpc.pb.h"

namespace cadp {

class PendingPolicyService final : public v1::PolicyService::CallbackService {
 public:
  grpc::ServerUnaryReactor* Act(grpc::CallbackServerContext* ctx, const v1::ActRequest*,
                                v1::ActResponse*) override;
  grpc::ServerUnaryReactor* GetAttention(grpc::CallbackServerContext* ctx,
                                         const v1::GetAttentionRequest*,
                                         v1::GetAttentionResponse*) override;
  grpc::ServerUnaryReactor* CloseSession(grpc::CallbackServerContext* ctx,
                                         const v1::CloseSessionRequest*,
                                         v1::CloseSessionResponse*) override;
  grpc::ServerUnaryReactor* ExportPolicy(grpc::CallbackServerContext* ctx,
                                         const v1::ExportPolicyRequest*,
                                         v1::ExportPolicyResponse*) override;
};

class PendingTrainingService final : public v1::TrainingService::CallbackService {
 public:
#define CADP_PENDING_UNARY(Method)                                                               \
  grpc::ServerUnaryReactor* Method(grpc::CallbackServerContext* ctx, const v1::Method##Request*, \
                                   v1::Method##Response*) override;
  CADP_PENDING_UNARY(ListPresets)
  CADP_PENDING_UNARY(CreateRun)
  CADP_PENDING_UNARY(GetRun)
  CADP_PENDING_UNARY(ListRuns)
  CADP_PENDING_UNARY(StartRun)
  CADP_PENDING_UNARY(PauseRun)
  CADP_PENDING_UNARY(ResumeRun)
  CADP_PENDING_UNARY(StopRun)
  CADP_PENDING_UNARY(SetPhase)
  CADP_PENDING_UNARY(Evaluate)
  CADP_PENDING_UNARY(GetMetrics)
  CADP_PENDING_UNARY(SaveCheckpoint)
  CADP_PENDING_UNARY(RestoreRun)
  CADP_PENDING_UNARY(DeleteRun)
#undef CADP_PENDING_UNARY
  grpc::ServerWriteReactor<v1::RunEvent>* WatchRun(grpc::CallbackServerContext* ctx,
                                                   const v1::WatchRunRequest*) override;
};

}  // namespace cadp

#endif  // CADP_SERVER_PENDING_SERVICES_H_
