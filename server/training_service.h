// TrainingServiceImpl: cadp.v1.TrainingService on a RunManager (gRPC callback API).
//
// Short calls finish inline; calls that wait for a run's worker (create, start, pause, resume,
// stop, restore, checkpoint, evaluate, delete) run on the server's Executor and finish from there,
// so gRPC's callback threads never block (RESOURCE_EXHAUSTED when the executor is full).
// WatchRun streams a run's events from a per-stream thread, one write in flight: a stream lives
// as long as its run, so it never takes one of the executor's workers.
// Thread-safety: safe for concurrent use.
#ifndef CADP_SERVER_TRAINING_SERVICE_H_
#define CADP_SERVER_TRAINING_SERVICE_H_

#include <atomic>

#include "cadp/v1/training.grpc.pb.h"
#include "server/executor.h"
#include "server/run_manager.h"

namespace cadp {

// Conversions shared with the policy service.
absl::Status RunConfigFromProto(const v1::RunConfig& proto, Json* out);
void RunToProto(const Run& run, v1::Run* out);

class TrainingServiceImpl final : public v1::TrainingService::CallbackService {
 public:
  // `executor` runs the blocking calls; it must outlive the service.
  TrainingServiceImpl(RunManager* runs, const std::atomic<bool>* draining, Executor* executor)
      : runs_(runs), draining_(draining), executor_(executor) {}

#define CADP_TRAINING_UNARY(Method)                                                              \
  grpc::ServerUnaryReactor* Method(grpc::CallbackServerContext* ctx, const v1::Method##Request*, \
                                   v1::Method##Response*) override;
  CADP_TRAINING_UNARY(ListPresets)
  CADP_TRAINING_UNARY(CreateRun)
  CADP_TRAINING_UNARY(GetRun)
  CADP_TRAINING_UNARY(ListRuns)
  CADP_TRAINING_UNARY(StartRun)
  CADP_TRAINING_UNARY(PauseRun)
  CADP_TRAINING_UNARY(ResumeRun)
  CADP_TRAINING_UNARY(StopRun)
  CADP_TRAINING_UNARY(SetPhase)
  CADP_TRAINING_UNARY(Evaluate)
  CADP_TRAINING_UNARY(GetMetrics)
  CADP_TRAINING_UNARY(SaveCheckpoint)
  CADP_TRAINING_UNARY(RestoreRun)
  CADP_TRAINING_UNARY(DeleteRun)
#undef CADP_TRAINING_UNARY
  grpc::ServerWriteReactor<v1::RunEvent>* WatchRun(grpc::CallbackServerContext* ctx,
                                                   const v1::WatchRunRequest* request) override;

 private:
  RunManager* runs_;
  const std::atomic<bool>* draining_;
  Executor* executor_;
};

}  // namespace cadp

#endif  // CADP_SERVER_TRAINING_SERVICE_H_
