// EnvironmentServiceImpl: cadp.v1.EnvironmentService on an EnvironmentPool (gRPC callback API).
//
// Every handler validates, calls the pool and maps its absl::Status with ToGrpcStatus; the work
// per call (stepping a batch of environments) is short, so handlers finish inline.
// Thread-safety: safe for concurrent use (the pool serializes per environment).
#ifndef CADP_SERVER_ENVIRONMENT_SERVICE_H_
#define CADP_SERVER_ENVIRONMENT_SERVICE_H_

#include <atomic>

#include "cadp/v1/environment.grpc.pb.h"
#include "server/environment_pool.h"

namespace cadp {

class EnvironmentServiceImpl final : public v1::EnvironmentService::CallbackService {
 public:
  // `pool` and `draining` must outlive the service. While `draining` is true every call answers
  // UNAVAILABLE.
  EnvironmentServiceImpl(EnvironmentPool* pool, const std::atomic<bool>* draining)
      : pool_(pool), draining_(draining) {}

  grpc::ServerUnaryReactor* ListScenarios(grpc::CallbackServerContext* ctx,
                                          const v1::ListScenariosRequest* request,
                                          v1::ListScenariosResponse* response) override;
  grpc::ServerUnaryReactor* CreateEnvironments(grpc::CallbackServerContext* ctx,
                                               const v1::CreateEnvironmentsRequest* request,
                                               v1::CreateEnvironmentsResponse* response) override;
  grpc::ServerUnaryReactor* ResetEnvironments(grpc::CallbackServerContext* ctx,
                                              const v1::ResetEnvironmentsRequest* request,
                                              v1::ResetEnvironmentsResponse* response) override;
  grpc::ServerUnaryReactor* StepEnvironments(grpc::CallbackServerContext* ctx,
                                             const v1::StepEnvironmentsRequest* request,
                                             v1::StepEnvironmentsResponse* response) override;
  grpc::ServerUnaryReactor* GetFrames(grpc::CallbackServerContext* ctx,
                                      const v1::GetFramesRequest* request,
                                      v1::GetFramesResponse* response) override;
  grpc::ServerUnaryReactor* GetEnvironmentStats(grpc::CallbackServerContext* ctx,
                                                const v1::GetEnvironmentStatsRequest* request,
                                                v1::GetEnvironmentStatsResponse* response) override;
  grpc::ServerUnaryReactor* ListEnvironments(grpc::CallbackServerContext* ctx,
                                             const v1::ListEnvironmentsRequest* request,
                                             v1::ListEnvironmentsResponse* response) override;
  grpc::ServerUnaryReactor* CloseEnvironments(grpc::CallbackServerContext* ctx,
                                              const v1::CloseEnvironmentsRequest* request,
                                              v1::CloseEnvironmentsResponse* response) override;
  // A client hosting a scenario remote/<name>: server/host_stream.h.
  grpc::ServerBidiReactor<v1::HostEnvironmentsRequest, v1::HostEnvironmentsResponse>*
  HostEnvironments(grpc::CallbackServerContext* ctx) override;

 private:
  EnvironmentPool* pool_;
  const std::atomic<bool>* draining_;
};

}  // namespace cadp

#endif  // CADP_SERVER_ENVIRONMENT_SERVICE_H_
