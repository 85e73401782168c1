# libcadp_client (cadp::Client, policy files), libcadp_decentralized_policy (the exported policy's
# forward without the server) and the cadpctl command-line tool.
add_library(cadp_client client.cc host.cc npz.cc policy_file.cc)
target_link_libraries(cadp_client PUBLIC cadp_api cadp_util gRPC::grpc++ absl::time
                      absl::synchronization)
target_link_libraries(cadp_client PRIVATE PkgConfig::LIBZIP)
cadp_warnings(cadp_client)

# The forward is core's Policy (core/agents), so the equations exist once.
add_library(cadp_decentralized_policy decentralized_policy.cc)
target_link_libraries(cadp_decentralized_policy PUBLIC cadp_client cadp_agents)
cadp_warnings(cadp_decentralized_policy)

# cadpctl (clients/cpp/cadpctl/): its command table, parser and output, then one file per command
# group.
add_library(cadpctl_command cadpctl/command.cc cadpctl/output.cc)
target_link_libraries(cadpctl_command PUBLIC cadp_client cadp_util absl::flags_marshalling
                      absl::str_format absl::strings absl::time)
cadp_warnings(cadpctl_command)

add_executable(cadpctl cadpctl/main.cc cadpctl/health.cc
               cadpctl/environments.cc cadpctl/runs.cc cadpctl/policy.cc cadpctl/export.cc)
# cadpctl env-script runs the scripted baselines in-process, so the tool also links the simulator;
# policy-q runs an exported policy file.
target_link_libraries(cadpctl PRIVATE cadpctl_command cadp_client cadp_decentralized_policy
                      cadp_envs absl::str_format)
cadp_warnings(cadpctl)

if(CADP_BUILD_TESTS)
  cadp_test(NAME cpp_client_test
            SOURCES npz_test.cc cadpctl/command_test.cc
            LIBS cadp_decentralized_policy cadpctl_command
            LABELS client)
endif()
