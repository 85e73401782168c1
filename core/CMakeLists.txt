# The engine: no gRPC, no generated proto types. Dependency direction:
# runtime -> agents, mixers, learners, envs -> nn -> util.
add_subdirectory(util)
add_subdirectory(nn)
add_subdirectory(envs)
add_subdirectory(agents)
add_subdirectory(mixers)
add_subdirectory(learners)
add_subdirectory(runtime)
