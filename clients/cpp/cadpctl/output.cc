#include "clients/cpp/cadpctl/output.h"

#include <iostream>

#include "google/protobuf/util/json_util.h"

namespace cadp::cadpctl {

int Fail(const absl::Status& status) {
  std::cerr << "cadpctl: " << absl::StatusCodeToString(status.code()) << ": " << status.message()
            << "\n";
  return 1;
}

std::string ToJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string out;
  if (!google::protobuf::util::MessageToJsonString(message, &out, options).ok()) return "{}";
  return out;
}

std::string ModeName(v1::ExecutionMode m) {
  return m == v1::EXECUTION_MODE_CENTRALIZED ? "c" : "d";
}

}  // namespace cadp::cadpctl
