#include "server/pending_services.h"

#include <string>

#include "absl/strings/str_cat.h"

namespace cadp {
namespace {

constexpr char kPolicyPending[] =
    " is not built yet: acting, attention and export need trained runs, which arrive with the "
    "learning engine and the train-and-act issue";
constexpr char kTrainingPending[] =
    " is not built yet: runs (presets, the learner, evaluation, checkpoints) arrive with the "
    "learning-engine issue";

std::string PendingMessage(const char* reason, const char* method) {
  return absl::StrCat(reason == kPolicyPending ? "PolicyService." : "TrainingService.", method,
                      reason);
}

grpc::ServerUnaryReactor* Unimplemented(grpc::CallbackServerContext* ctx, const char* reason,
                                        const char* method) {
  const std::string message = PendingMessage(reason, method);
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  reactor->Finish(grpc::Status(grpc::StatusCode::UNIMPLEMENTED, message));
  return reactor;
}

// A server stream that ends at once with UNIMPLEMENTED.
class UnimplementedStream : public grpc::ServerWriteReactor<v1::RunEvent> {
 public:
  explicit UnimplementedStream(std::string message) {
    Finish(grpc::Status(grpc::StatusCode::UNIMPLEMENTED, message));
  }
  void OnDone() override { delete this; }
};

}  // namespace

grpc::ServerUnaryReactor* PendingPolicyService::Act(grpc::CallbackServerContext* ctx,
                                                    const v1::ActRequest*, v1::ActResponse*) {
  return Unimplemented(ctx, kPolicyPending, "Act");
}
grpc::ServerUnaryReactor* PendingPolicyService::GetAttention(grpc::CallbackServerContext* ctx,
                                                             const v1::GetAttentionRequest*,
                                                             v1::GetAttentionResponse*) {
  return Unimplemented(ctx, kPolicyPending, "GetAttention");
}
grpc::ServerUnaryReactor* PendingPolicyService::CloseSession(grpc::CallbackServerContext* ctx,
                                                             const v1::CloseSessionRequest*,
                                                             v1::CloseSessionResponse*) {
  return Unimplemented(ctx, kPolicyPending, "CloseSession");
}
grpc::ServerUnaryReactor* PendingPolicyService::ExportPolicy(grpc::CallbackServerContext* ctx,
                                                             const v1::ExportPolicyRequest*,
                                                             v1::ExportPolicyResponse*) {
  return Unimplemented(ctx, kPolicyPending, "ExportPolicy");
}

#define CADP_PENDING_UNARY(Method)                                                           \
  grpc::ServerUnaryReactor* PendingTrainingService::Method(                                  \
      grpc::CallbackServerContext* ctx, const v1::Method##Request*, v1::Method##Response*) { \
    return Unimplemented(ctx, kTrainingPending, #Method);                                    \
  }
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

grpc::ServerWriteReactor<v1::RunEvent>* PendingTrainingService::WatchRun(
    grpc::CallbackServerContext*, const v1::WatchRunRequest*) {
  return new UnimplementedStream(PendingMessage(kTrainingPending, "WatchRun"));
}

}  // namespace cadp
