// Conversions between core types and cadp.v1 messages (the only place besides the services that
// sees both).
#ifndef CADP_SERVER_CONVERT_H_
#define CADP_SERVER_CONVERT_H_

#include "cadp/v1/environment.pb.h"
#include "core/envs/environment.h"
#include "core/envs/registry.h"
#include "server/environment_pool.h"

namespace cadp {

void ToProto(const EnvironmentSpec& spec, v1::EnvironmentSpec* out);
// The fields as they are (a host's registration); ValidateHostRegistration checks them.
EnvironmentSpec FromProto(const v1::EnvironmentSpec& spec);
void ToProto(const Frame& frame, v1::Frame* out);
void ToProto(const EnvironmentBatchData& batch, v1::TensorEncoding encoding,
             v1::EnvironmentBatch* out);
void ToProto(const EnvironmentCounters& counters, v1::EnvironmentStats* out);

}  // namespace cadp

#endif  // CADP_SERVER_CONVERT_H_
