# The SMAC-compatible combat simulator, compiled into cadp_envs so that the registry can call
# RegisterCombatScenarios().
target_sources(cadp_envs PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/units.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/scenarios.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/combat_env.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/combat_observations.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/combat_options.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/combat_pathing.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/combat_rules.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/combat_spawn.cc
)
target_link_libraries(cadp_envs PUBLIC absl::status absl::statusor absl::strings)

if(CADP_BUILD_TESTS)
  cadp_test(NAME combat_test SOURCES combat_test.cc LIBS cadp_envs
            LABELS envs)
  cadp_test(NAME combat_exploit_test SOURCES exploit_test.cc LIBS cadp_envs
            LABELS envs)
  cadp_test(NAME combat_behaviour_test SOURCES behaviour_test.cc LIBS cadp_envs
            LABELS envs behaviour)
  cadp_test(NAME combat_alloc_test SOURCES combat_alloc_test.cc LIBS cadp_envs
            LABELS envs)
endif()
