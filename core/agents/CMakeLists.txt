# core/agents: the RNN and CADP agent networks (tape; PyMARL's and on-policy's MAPPO actor), the
# immutable acting Policy, and the centralized critic (MAPPO's) with its inputs.
add_library(cadp_agents agent_network.cc critic_inputs.cc critic_network.cc policy.cc)
target_link_libraries(cadp_agents PUBLIC cadp_nn cadp_util absl::status absl::statusor
                      absl::strings absl::span)
cadp_warnings(cadp_agents)

if(CADP_BUILD_TESTS)
  cadp_test(NAME agents_test
            SOURCES agent_network_test.cc critic_inputs_test.cc policy_test.cc
            LIBS cadp_agents
            LABELS agents)
endif()
