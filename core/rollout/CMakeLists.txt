# core/rollout: data collection, shared by the algorithms and the runtime: the episode runner
# (k environments stepped together under one batched policy), the replay buffer of whole
# episodes, exploration schedules and action selection.
add_library(cadp_rollout episode_runner.cc replay_buffer.cc)
target_link_libraries(cadp_rollout PUBLIC cadp_agents cadp_envs cadp_nn cadp_util
                      absl::status absl::statusor)
cadp_warnings(cadp_rollout)

if(CADP_BUILD_TESTS)
  cadp_test(NAME rollout_test
            SOURCES replay_buffer_test.cc episode_runner_test.cc action_selection_test.cc
            LIBS cadp_rollout
            LABELS rollout)
endif()
