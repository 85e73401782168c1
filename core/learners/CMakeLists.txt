# core/learners: the value-based learners (the Q-learner with the CADP pruning loss, Weighted QMIX,
# QTRAN-base), what they share, and the on-policy pieces (ValueNorm, GAE).
add_library(cadp_learners advantages.cc learner_batch.cc learner_networks.cc max_q_learner.cc
            ppo_learner.cc pruning_loss.cc q_learner.cc qtran_learner.cc)
target_link_libraries(cadp_learners PUBLIC cadp_agents cadp_mixers cadp_nn cadp_util
                      absl::status absl::statusor)
cadp_warnings(cadp_learners)

if(CADP_BUILD_TESTS)
  cadp_test(NAME learners_test
            SOURCES q_learner_test.cc advantages_test.cc
            LIBS cadp_learners cadp_envs
            LABELS learners gradcheck)
endif()

if(CADP_BUILD_TESTS)
  cadp_test(NAME matrix_game_learning_test
            SOURCES matrix_game_test.cc
            LIBS cadp_learners cadp_envs
            LABELS learners learning)
endif()

# The PyTorch oracles (cadp_oracle_test): the PyMARL and CADP agents, the mixers and each
# value-based learner's loss (tests/oracle/learner_oracle.py); MAPPO's actors (rMAPPO, CADP-PG)
# and critic (tests/oracle/mappo_oracle.py).
if(CADP_BUILD_TESTS)
  cadp_oracle_test(NAME learner SOURCES learner_oracle_test.cc LIBS cadp_learners LABELS learners)
  cadp_oracle_test(NAME mappo SOURCES mappo_oracle_test.cc LIBS cadp_learners LABELS learners)
endif()
