# core/learners: the value-based learners (the Q-learner with the CADP pruning loss, Weighted QMIX,
# QTRAN-base), what they share, and the on-policy pieces (ValueNorm, GAE).
add_library(cadp_learners advantages.cc learner_batch.cc learner_networks.cc max_q_learner.cc
            q_learner.cc qtran_learner.cc)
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

# The PyTorch oracle for the agent, the mixers and the learner loss: a CTest fixture runs
# tests/oracle/learner_oracle.py (Debian's python3-torch) into the build directory first; without
# torch the fixture and the tests fail (they do not skip).
if(CADP_BUILD_TESTS)
  set(LEARNER_ORACLE_SCRIPT ${PROJECT_SOURCE_DIR}/tests/oracle/learner_oracle.py)
  set(LEARNER_ORACLE_FIXTURE ${CMAKE_BINARY_DIR}/oracle/learner_oracle.txt)
  add_test(NAME learner_oracle_fixture
           COMMAND ${CADP_ORACLE_PYTHON} ${LEARNER_ORACLE_SCRIPT} --out ${LEARNER_ORACLE_FIXTURE})
  set_tests_properties(learner_oracle_fixture PROPERTIES FIXTURES_SETUP learner_oracle
                       LABELS "learners;oracle;unit")
  add_executable(learner_oracle_test learner_oracle_test.cc)
  set_target_properties(learner_oracle_test PROPERTIES RUNTIME_OUTPUT_DIRECTORY
                        ${CMAKE_BINARY_DIR}/tests)
  target_link_libraries(learner_oracle_test PRIVATE cadp_learners GTest::gtest_main)
  target_compile_definitions(learner_oracle_test PRIVATE
      CADP_LEARNER_ORACLE_FIXTURE="${LEARNER_ORACLE_FIXTURE}"
      CADP_LEARNER_ORACLE_SCRIPT="${LEARNER_ORACLE_SCRIPT}"
      CADP_LEARNER_ORACLE_PYTHON="${CADP_ORACLE_PYTHON}")
  cadp_warnings(learner_oracle_test)
  gtest_discover_tests(learner_oracle_test DISCOVERY_TIMEOUT 60
                       PROPERTIES FIXTURES_REQUIRED learner_oracle)
  cadp_label_discovered_tests(learner_oracle_test learners oracle)
endif()

