# The football approximation of GRF's academy scenarios, compiled into cadp_envs so that the
# registry can call RegisterFootballScenarios().
target_sources(cadp_envs PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/football_env.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/football_actions.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/football_ai.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/football_physics.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/football_scripts.cc
)

if(CADP_BUILD_TESTS)
  cadp_test(NAME football_test SOURCES football_test.cc LIBS cadp_envs LABELS envs)
endif()
