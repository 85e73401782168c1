#include "core/rollout/action_selection.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"

namespace cadp {
namespace {

const std::vector<float> kOutputs = {0.5f, 2.0f, -1.0f, 1.0f, 3.0f};
const std::vector<uint8_t> kMask = {1, 1, 1, 1, 0};  // the best output is unavailable

std::vector<float> Probabilities(const ActionSelector& s) {
  std::vector<float> p(kOutputs.size());
  s.Probabilities(kOutputs.data(), kMask.data(), 5, p.data());
  return p;
}

TEST(ActionSelectionTest, ProbabilitiesAreEachStrategysDistribution) {
  const std::vector<float> eps = Probabilities(ActionSelector::EpsilonGreedy(0.2));
  EXPECT_FLOAT_EQ(eps[1], 0.8f + 0.05f);  // the available argmax
  EXPECT_FLOAT_EQ(eps[0], 0.05f);
  EXPECT_EQ(eps[4], 0.0f);
  EXPECT_EQ(Probabilities(ActionSelector::Greedy()), (std::vector<float>{0, 1, 0, 0, 0}));
  const std::vector<float> soft = Probabilities(ActionSelector::Sample());
  double z = std::exp(0.5) + std::exp(2.0) + std::exp(-1.0) + std::exp(1.0);
  EXPECT_NEAR(soft[0], std::exp(0.5) / z, 1e-6);
  EXPECT_NEAR(soft[1], std::exp(2.0) / z, 1e-6);
  EXPECT_EQ(soft[4], 0.0f);
  for (const auto& p : {eps, soft}) {
    double sum = 0;
    for (float v : p) sum += v;
    EXPECT_NEAR(sum, 1.0, 1e-6);
  }
}

// Select draws from the distribution Probabilities gives: frequencies over 40000 draws within
// 5 standard deviations, and never an unavailable action.
TEST(ActionSelectionTest, SelectFollowsProbabilities) {
  for (const ActionSelector& s : {ActionSelector::EpsilonGreedy(0.3), ActionSelector::Sample()}) {
    Rng rng(11);
    const int draws = 40000;
    std::vector<int> counts(5, 0);
    for (int i = 0; i < draws; ++i) ++counts[s.Select(kOutputs.data(), kMask.data(), 5, rng)];
    const std::vector<float> p = Probabilities(s);
    EXPECT_EQ(counts[4], 0);
    for (int j = 0; j < 4; ++j) {
      const double sd = std::sqrt(draws * p[j] * (1 - p[j]));
      EXPECT_NEAR(counts[j], draws * p[j], 5 * sd + 1) << "action " << j;
    }
  }
}

TEST(ActionSelectionTest, GreedyDrawsNothingAndEpsilonGreedyIsPymarlsSelector) {
  Rng rng(3), copy(3);
  EXPECT_EQ(ActionSelector::Greedy().Select(kOutputs.data(), kMask.data(), 5, rng), 1);
  EXPECT_EQ(rng.state(), copy.state());
  EXPECT_FALSE(ActionSelector::Greedy().draws());
  for (int i = 0; i < 200; ++i) {
    EXPECT_EQ(ActionSelector::EpsilonGreedy(0.5).Select(kOutputs.data(), kMask.data(), 5, rng),
              SelectAction(kOutputs.data(), kMask.data(), 5, 0.5, copy));
  }
  EXPECT_EQ(rng.state(), copy.state());
}

}  // namespace
}  // namespace cadp
