# gRPC services: translate proto <-> core, validate, map absl::Status -> grpc::Status.
add_library(cadp_server_lib
  auth.cc
  convert.cc
  environment_pool.cc
  environment_service.cc
  executor.cc
  host_stream.cc
  policy_service.cc
  run_manager.cc
  server.cc
  server_credentials.cc
  training_service.cc
)
target_link_libraries(cadp_server_lib PUBLIC cadp_runtime cadp_envs cadp_api gRPC::grpc++
                      gRPC::grpc++_reflection absl::flat_hash_set)
cadp_warnings(cadp_server_lib)

add_executable(cadp-server main.cc)
target_link_libraries(cadp-server PRIVATE cadp_server_lib absl::flags absl::flags_parse absl::flags_usage)
cadp_warnings(cadp-server)

if(CADP_BUILD_TESTS)
  cadp_test(NAME server_test SOURCES auth_test.cc environment_pool_test.cc executor_test.cc
            host_stream_test.cc
            LIBS cadp_server_lib
            LABELS server)
  # auth_test lists the protos to check that each of their methods has a role.
  target_compile_definitions(server_test PRIVATE CADP_PROTO_DIR="${PROJECT_SOURCE_DIR}/protos")
endif()
