# gRPC services: translate proto <-> core, validate, map absl::Status -> grpc::Status.
add_library(cadp_server_lib
  convert.cc
  environment_pool.cc
  environment_service.cc
  executor.cc
  policy_service.cc
  run_manager.cc
  server.cc
  training_service.cc
)
target_link_libraries(cadp_server_lib PUBLIC cadp_runtime cadp_envs cadp_api gRPC::grpc++
                      gRPC::grpc++_reflection absl::flat_hash_set)
cadp_warnings(cadp_server_lib)

add_executable(cadp-server main.cc)
target_link_libraries(cadp-server PRIVATE cadp_server_lib absl::flags absl::flags_parse absl::flags_usage)
cadp_warnings(cadp-server)

if(CADP_BUILD_TESTS)
  cadp_test(NAME server_test SOURCES environment_pool_test.cc executor_test.cc
            LIBS cadp_server_lib
            LABELS server)
endif()
