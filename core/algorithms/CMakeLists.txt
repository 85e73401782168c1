# core/algorithms: the Algorithm seam between a Run and a training algorithm, its registry, and
# the algorithms (the Q-learner family: q_learner, max_q_learner, qtran_learner, all episode
# replay; mappo, on-policy rollouts). Each algorithm registers itself from its own file, which nothing else references, so
# consumers link the archive whole (cadp_algorithms is that interface over
# cadp_algorithms_objects).
add_library(cadp_algorithms_objects STATIC algorithm.cc episode_replay.cc max_q_learning.cc
            on_policy.cc q_learning.cc qtran_learning.cc)
target_link_libraries(cadp_algorithms_objects PUBLIC cadp_learners cadp_rollout cadp_mixers
                      cadp_agents cadp_envs cadp_nn cadp_util absl::status absl::statusor
                      absl::strings)
cadp_warnings(cadp_algorithms_objects)
add_library(cadp_algorithms INTERFACE)
target_link_libraries(cadp_algorithms INTERFACE
                      "$<LINK_LIBRARY:WHOLE_ARCHIVE,cadp_algorithms_objects>")

if(CADP_BUILD_TESTS)
  cadp_test(NAME algorithms_test SOURCES algorithm_test.cc LIBS cadp_algorithms
            LABELS algorithms)
endif()
