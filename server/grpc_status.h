// The one place where absl::Status becomes grpc::Status (design section 5). The canonical codes
// 0-16 are numerically identical in Abseil and gRPC, so the mapping keeps code and message.
#ifndef CADP_SERVER_GRPC_STATUS_H_
#define CADP_SERVER_GRPC_STATUS_H_

#include <string>

#include "absl/status/status.h"
#include "grpcpp/support/status.h"

namespace cadp {

inline grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

}  // namespace cadp

#endif  // CADP_SERVER_GRPC_STATUS_H_
