add_library(cadp_envs
  environment.cc
  registry.cc
  matrix/matrix_games.cc
  remote/remote_env.cc
  scripted.cc
)
target_link_libraries(cadp_envs PUBLIC cadp_util absl::span absl::flat_hash_map absl::inlined_vector absl::synchronization absl::time)
cadp_warnings(cadp_envs)
add_subdirectory(combat)
add_subdirectory(football)

if(CADP_BUILD_TESTS)
  # The shared harness every registered scenario runs.
  cadp_test(NAME envs_conformance_test SOURCES conformance_test.cc LIBS cadp_envs
            LABELS envs)
  cadp_test(NAME envs_test SOURCES environment_test.cc matrix/matrix_games_test.cc scripted_test.cc
            LIBS cadp_envs
            LABELS envs)
  cadp_test(NAME remote_env_test SOURCES remote/remote_env_test.cc LIBS cadp_envs LABELS envs)
endif()
