# The engine: no gRPC, no generated proto types. The layers and their arrows (docs/architecture.md,
# checked by tests/python/test_layering.py): runtime -> algorithms -> learners, rollout ->
# agents, mixers -> nn, envs -> util, where envs holds what the others read about environments
# (spec.h, episode_batch.h) and rollout the data collection (runner, replay, exploration).
add_subdirectory(util)
add_subdirectory(nn)
add_subdirectory(envs)
add_subdirectory(agents)
add_subdirectory(mixers)
add_subdirectory(learners)
add_subdirectory(rollout)
add_subdirectory(algorithms)
add_subdirectory(runtime)
