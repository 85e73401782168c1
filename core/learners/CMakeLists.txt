# core/learners: the Q-learner (TD + CADP pruning loss).
add_library(cadp_learners q_learner.cc)
target_link_libraries(cadp_learners PUBLIC cadp_agents cadp_mixers cadp_nn cadp_util
                      absl::status absl::statusor)
cadp_warnings(cadp_learners)

if(CADP_BUILD_TESTS)
  cadp_test(NAME learners_test
            SOURCES q_learner_test.cc
            LIBS cadp_learners cadp_envs
            LABELS learners)
endif()

if(CADP_BUILD_TESTS)
  cadp_test(NAME matrix_game_learning_test
            SOURCES matrix_game_test.cc
            LIBS cadp_learners cadp_envs
            LABELS learning)
endif()
