#include "core/agents/critic_inputs.h"

#include "gtest/gtest.h"

namespace cadp {
namespace {

// One episode, one transition (two slots), two agents, O = 2, S = 3, A = 3; agent 1 is dead at
// slot 1 (only its no-op available).
EpisodeBatch TinyBatch() {
  EpisodeBatch b;
  b.batch_size = 1, b.max_t = 1, b.n_agents = 2, b.obs_size = 2, b.state_size = 3,
  b.n_actions = 3;
  b.Resize();
  for (size_t k = 0; k < b.obs.size(); ++k) b.obs[k] = 10.0f + k;      // slot, agent, feature
  for (size_t k = 0; k < b.state.size(); ++k) b.state[k] = 100.0f + k;  // slot, feature
  b.avail_actions = {0, 1, 1, 1, 1, 0,   // slot 0: both alive
                     0, 1, 0, 1, 0, 0};  // slot 1: agent 1 has only its no-op
  return b;
}

TEST(CriticInputsTest, AgentSpecificRowsAreStateObsAndId) {
  nn::MatrixD x;
  BuildCriticInputs(CriticInput::kAgentSpecific, /*death_mask=*/false, TinyBatch(), &x);
  ASSERT_EQ(x.rows(), 4);
  ASSERT_EQ(x.cols(), CriticInputSize(CriticInput::kAgentSpecific, 2, 2, 3));
  ASSERT_EQ(x.cols(), 3 + 2 + 2);
  // Row (t*B + b)*N + i = slot 1, agent 0: state of slot 1, that agent's obs, onehot(0).
  const Eigen::RowVectorXd expected = (Eigen::RowVectorXd(7) << 103, 104, 105, 14, 15, 1, 0)
                                          .finished();
  EXPECT_EQ(x.row(2), expected);
  EXPECT_EQ(x(3, 6), 1.0);  // slot 1, agent 1: onehot(1) ...
  EXPECT_EQ(x(3, 3), 16.0);  // ... and its obs, dead but not masked
}

TEST(CriticInputsTest, DeathMaskingLeavesOnlyTheIdAndStateIdDropsTheObs) {
  nn::MatrixD x;
  BuildCriticInputs(CriticInput::kAgentSpecific, /*death_mask=*/true, TinyBatch(), &x);
  const Eigen::RowVectorXd dead = (Eigen::RowVectorXd(7) << 0, 0, 0, 0, 0, 0, 1).finished();
  EXPECT_EQ(x.row(3), dead);
  EXPECT_EQ(x(2, 0), 103.0);  // a living agent keeps its row
  BuildCriticInputs(CriticInput::kStateId, /*death_mask=*/false, TinyBatch(), &x);
  ASSERT_EQ(x.cols(), 3 + 2);
  const Eigen::RowVectorXd state_id = (Eigen::RowVectorXd(5) << 100, 101, 102, 0, 1).finished();
  EXPECT_EQ(x.row(1), state_id);  // slot 0, agent 1
}

}  // namespace
}  // namespace cadp
