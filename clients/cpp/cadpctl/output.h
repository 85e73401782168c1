// How cadpctl's commands report a failed call and print what more than one command group prints.
#ifndef CADP_CLIENTS_CPP_CADPCTL_OUTPUT_H_
#define CADP_CLIENTS_CPP_CADPCTL_OUTPUT_H_

#include <string>

#include "absl/status/status.h"
#include "cadp/v1/policy.pb.h"
#include "google/protobuf/message.h"

namespace cadp::cadpctl {

// Prints "cadpctl: CODE: message" to stderr; returns 1, the exit status of a failed call.
int Fail(const absl::Status& status);

// The message as indented JSON with proto field names and every primitive field.
std::string ToJson(const google::protobuf::Message& message);

// "c" or "d".
std::string ModeName(v1::ExecutionMode m);

}  // namespace cadp::cadpctl

#endif  // CADP_CLIENTS_CPP_CADPCTL_OUTPUT_H_
