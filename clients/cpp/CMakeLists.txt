# libcadp_client (cadp::Client) and the cadpctl command-line tool.
add_library(cadp_client client.cc)
target_link_libraries(cadp_client PUBLIC cadp_api cadp_util gRPC::grpc++ absl::time)
cadp_warnings(cadp_client)

add_executable(cadpctl cadpctl.cc)
# cadpctl env-script runs the scripted baselines in-process, so the tool also links the simulator.
target_link_libraries(cadpctl PRIVATE cadp_client cadp_envs absl::flags absl::flags_parse absl::flags_usage
                      absl::str_format)
cadp_warnings(cadpctl)
