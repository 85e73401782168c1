#include "core/rollout/episode_runner.h"

#include <memory>
#include <vector>

#include "core/agents/policy.h"
#include "core/envs/registry.h"
#include "core/rollout/replay_buffer.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

// A timeout is stored as PyMARL's runner stores it, terminated != info.episode_limit: not
// bootstrapped by default (SMAC's terminated), bootstrapped with continuing_episode.
TEST(EpisodeRunnerTest, StoresTimeoutsAsPymarlDoes) {
  for (bool continuing : {false, true}) {
    // Three steps: the armies of 3m cannot meet in that time, so every episode times out.
    auto env =
        MakeEnvironment("combat/3m",
                        EnvironmentOptions({{"episode_limit", "3"},
                                            {"continuing_episode", continuing ? "true" : "false"}}),
                        1);
    ASSERT_TRUE(env.ok()) << env.status();
    std::vector<std::unique_ptr<Environment>> envs;
    envs.push_back(std::move(*env));
    EpisodeRunner runner(std::move(envs));
    const EnvironmentSpec& spec = runner.spec();
    AgentConfig config;
    config.kind = AgentKind::kRnn;
    config.hidden_dim = 8;
    Rng rng(1);
    AgentNetwork<float> net(config, spec.n_agents, spec.n_actions, spec.obs_size, &rng);
    auto policy = Policy::FromNetwork(net);
    std::vector<EpisodeBatch> records{ReplayBuffer::NewEpisode(spec)};
    auto summaries = runner.Run(*policy, ExecutionMode::kDecentralized, 1.0, rng, &records);
    ASSERT_TRUE(summaries.ok()) << summaries.status();
    EXPECT_EQ((*summaries)[0].length, 3) << "continuing " << continuing;
    EXPECT_FALSE((*summaries)[0].battle_won);
    for (int t = 0; t < 3; ++t) {
      EXPECT_EQ(records[0].filled[t], 1);
      EXPECT_EQ(records[0].terminated[t], t == 2 && !continuing ? 1 : 0)
          << "t " << t << " continuing " << continuing;
    }
  }
}

}  // namespace
}  // namespace cadp
