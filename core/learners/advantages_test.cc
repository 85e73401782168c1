#include "core/learners/advantages.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"

namespace cadp {
namespace {

// Numbers worked by hand from on-policy's update rule (baselines-vd-pg.md 1.6), with beta 0.5
// so that the debias term matters: after {1, 3} and {5}, m = 3, m2 = 13.75, d = 0.75.
TEST(ValueNormTest, FollowsTheRunningDebiasedMoments) {
  ValueNorm norm(/*beta=*/0.5);
  EXPECT_EQ(norm.mean(), 0.0);
  EXPECT_DOUBLE_EQ(norm.variance(), 1e-2);  // the clamp, before any update
  const std::vector<float> first = {1, 3}, second = {5};
  norm.Update(first);
  EXPECT_DOUBLE_EQ(norm.mean(), 2.0);
  EXPECT_DOUBLE_EQ(norm.variance(), 1.0);
  norm.Update(second);
  EXPECT_DOUBLE_EQ(norm.mean(), 4.0);
  EXPECT_NEAR(norm.variance(), 13.75 / 0.75 - 16.0, 1e-12);
  EXPECT_NEAR(norm.Normalize(4.0), 0.0, 1e-12);
  EXPECT_NEAR(norm.Denormalize(norm.Normalize(7.25)), 7.25, 1e-12);
  EXPECT_NEAR(norm.Denormalize(1.0), 4.0 + std::sqrt(13.75 / 0.75 - 16.0), 1e-12);
}

TEST(ValueNormTest, ClampsTheVarianceAndKeepsItsStateInACheckpoint) {
  ValueNorm norm;  // beta 0.99999: in effect cumulative averages of the minibatch moments
  const std::vector<float> constant = {2, 2, 2};
  norm.Update(constant);
  EXPECT_NEAR(norm.mean(), 2.0, 1e-9);
  EXPECT_DOUBLE_EQ(norm.variance(), 1e-2);  // sigma >= 0.1
  const std::vector<float> spread = {-10, 30};
  norm.Update(spread);
  nn::TensorArchive archive;
  norm.Save("critic.value_norm", &archive);
  ValueNorm restored;
  ASSERT_TRUE(restored.Load("critic.value_norm", archive).ok());
  EXPECT_EQ(restored.mean(), norm.mean());
  EXPECT_EQ(restored.variance(), norm.variance());
  EXPECT_FALSE(restored.Load("missing", archive).ok());
}

// Three steps with a terminal after step 1 (m_2 = 0): no bootstrap across it, and the new
// episode at step 2 bootstraps from v_3. Worked by hand with gamma 0.9, lambda 0.5.
TEST(GaeTest, StopsAtATerminalStepAndBootstrapsAfterIt) {
  const std::vector<float> rewards = {1, 2, 3}, values = {0.5f, 1.0f, 1.5f, 2.0f},
                           next_masks = {1, 0, 1};
  std::vector<float> adv(3), ret(3);
  ComputeGae(rewards, values, next_masks, 0.9, 0.5, absl::MakeSpan(adv), absl::MakeSpan(ret));
  EXPECT_NEAR(adv[2], 3.3, 1e-6);   // 3 + 0.9 * 2.0 - 1.5
  EXPECT_NEAR(adv[1], 1.0, 1e-6);   // 2 - 1.0: the episode ended
  EXPECT_NEAR(adv[0], 1.85, 1e-6);  // (1 + 0.9 * 1.0 - 0.5) + 0.9 * 0.5 * 1.0
  EXPECT_NEAR(ret[0], 2.35, 1e-6);
  EXPECT_NEAR(ret[1], 2.0, 1e-6);
  EXPECT_NEAR(ret[2], 4.8, 1e-6);
  // lambda = gamma = 1: the returns are the rewards to the episode's end (plus the bootstrap).
  ComputeGae(rewards, values, next_masks, 1.0, 1.0, absl::MakeSpan(adv), absl::MakeSpan(ret));
  EXPECT_NEAR(ret[0], 3.0, 1e-6);
  EXPECT_NEAR(ret[2], 5.0, 1e-6);
}

TEST(GaeTest, AdvantagesAreNormalisedOverActiveEntriesOnly) {
  std::vector<float> adv = {1, 2, 3, 100};
  const std::vector<float> active = {1, 1, 1, 0};  // a dead agent's step
  NormalizeAdvantages(absl::MakeSpan(adv), active);
  const double std = std::sqrt(2.0 / 3.0);
  EXPECT_NEAR(adv[0], -1 / (std + 1e-5), 1e-5);
  EXPECT_NEAR(adv[1], 0.0, 1e-6);
  EXPECT_NEAR(adv[3], 98 / (std + 1e-5), 1e-3);  // applied to every entry
  std::vector<float> none = {1, 2};
  NormalizeAdvantages(absl::MakeSpan(none), std::vector<float>{0, 0});
  EXPECT_EQ(none, (std::vector<float>{1, 2}));
}

}  // namespace
}  // namespace cadp
