# The training runtime: the Run (its loop over an Algorithm, evaluation, checkpoints, metrics and
# files), acting sessions, run configs and presets, and the local trainer cadp-train.
add_library(cadp_runtime
  acting_sessions.cc
  presets.cc
  run.cc
  run_checkpoint.cc
  run_evaluation.cc
  run_files.cc
  run_config.cc
)
target_link_libraries(cadp_runtime PUBLIC cadp_algorithms cadp_rollout cadp_learners cadp_envs
                      cadp_nn cadp_util)
cadp_warnings(cadp_runtime)

add_executable(cadp-train cadp_train.cc)
target_link_libraries(cadp-train PRIVATE cadp_runtime absl::flags absl::flags_parse
                      absl::flags_usage absl::str_format)
cadp_warnings(cadp-train)

if(CADP_BUILD_TESTS)
  cadp_test(NAME runtime_test
            SOURCES run_config_test.cc acting_sessions_test.cc
            LIBS cadp_runtime
            LABELS runtime)
  cadp_test(NAME run_test SOURCES run_test.cc run_hosted_test.cc LIBS cadp_runtime LABELS runtime)
  cadp_test(NAME extension_test SOURCES extension_test.cc LIBS cadp_runtime LABELS runtime)
endif()

if(CADP_BUILD_TESTS)
  cadp_test(NAME run_learning_test SOURCES run_learning_test.cc LIBS cadp_runtime
            LABELS runtime learning)
endif()
