#include "core/rollout/replay_buffer.h"

#include <set>

#include "core/rollout/exploration.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

EnvironmentSpec SmallSpec() {
  EnvironmentSpec s;
  s.n_agents = 2;
  s.n_actions = 3;
  s.obs_size = 2;
  s.state_size = 3;
  s.episode_limit = 5;
  return s;
}

// An episode whose every entry encodes (id, slot) so copies can be traced.
EpisodeBatch MakeEpisode(int id, int length) {
  EpisodeBatch e = ReplayBuffer::NewEpisode(SmallSpec());
  for (int t = 0; t <= length; ++t) {
    for (int j = 0; j < 4; ++j) e.obs[t * 4 + j] = id * 100 + t;
    for (int j = 0; j < 3; ++j) e.state[t * 3 + j] = id * 100 + t;
    for (int j = 0; j < 6; ++j) e.avail_actions[t * 6 + j] = 1;
    if (t < length) {
      e.actions[t * 2] = e.actions[t * 2 + 1] = t % 3;
      e.reward[t] = id;
      e.terminated[t] = t == length - 1;
      e.filled[t] = 1;
    }
  }
  return e;
}

TEST(ReplayBufferTest, SamplesDistinctEpisodesTruncatedToTheLongest) {
  ReplayBuffer buffer(10, SmallSpec());
  for (int id = 1; id <= 4; ++id) buffer.Insert(MakeEpisode(id, id), id);
  EXPECT_EQ(buffer.size(), 4);
  EXPECT_FALSE(buffer.CanSample(5));
  Rng rng(3);
  EpisodeBatch batch;
  buffer.Sample(4, rng, &batch);
  EXPECT_EQ(batch.max_t, 4);  // the longest of all four
  std::set<int> ids;
  for (int b = 0; b < 4; ++b) {
    const int id = static_cast<int>(batch.reward[b * 4]);
    ids.insert(id);
    for (int t = 0; t < 4; ++t) {
      EXPECT_EQ(batch.filled[b * 4 + t], t < id ? 1 : 0);
      EXPECT_EQ(batch.reward[b * 4 + t], t < id ? id : 0);
      EXPECT_EQ(batch.terminated[b * 4 + t], t == id - 1 ? 1 : 0) << "episode " << id << " t " << t;
      EXPECT_EQ(batch.actions[(b * 4 + t) * 2 + 1], t < id ? t % 3 : 0);
    }
    for (int t = 0; t <= 4; ++t) {
      for (int j = 0; j < 3; ++j) {
        EXPECT_EQ(batch.state[(b * 5 + t) * 3 + j], t <= id ? id * 100 + t : 0);
      }
      EXPECT_EQ(batch.avail_actions[(b * 5 + t) * 6 + 5], t <= id ? 1 : 0);
    }
    // The final observation slot of a shorter episode is kept; later slots are zero.
    EXPECT_EQ(batch.obs[(b * 5 + id) * 4], id * 100 + id);
    if (id < 4) {
      EXPECT_EQ(batch.obs[(b * 5 + id + 1) * 4], 0);
    }
  }
  EXPECT_EQ(ids.size(), 4u);
}

TEST(ReplayBufferTest, RingReplacesTheOldestAndOverwritesStaleSlots) {
  ReplayBuffer buffer(2, SmallSpec());
  buffer.Insert(MakeEpisode(1, 5), 5);
  buffer.Insert(MakeEpisode(2, 5), 5);
  buffer.Insert(MakeEpisode(3, 1), 1);  // replaces episode 1
  Rng rng(1);
  EpisodeBatch batch;
  std::set<int> seen;
  for (int i = 0; i < 20; ++i) {
    buffer.Sample(1, rng, &batch);
    seen.insert(static_cast<int>(batch.reward[0]));
    if (batch.reward[0] == 3) {
      EXPECT_EQ(batch.max_t, 1);
    }
  }
  EXPECT_EQ(seen, (std::set<int>{2, 3}));
}

TEST(ReplayBufferTest, SamplingIsUniform) {
  ReplayBuffer buffer(8, SmallSpec());
  for (int id = 0; id < 8; ++id) buffer.Insert(MakeEpisode(id, 2), 2);
  Rng rng(5);
  EpisodeBatch batch;
  std::vector<int> counts(8, 0);
  for (int i = 0; i < 4000; ++i) {
    buffer.Sample(2, rng, &batch);
    ASSERT_NE(batch.reward[0], batch.reward[2]);  // without replacement
    ++counts[static_cast<int>(batch.reward[0])];
    ++counts[static_cast<int>(batch.reward[2])];
  }
  for (int c : counts) EXPECT_NEAR(c, 1000, 120);
}

TEST(ReplayBufferTest, SaveLoadRestoresContentsAndSampling) {
  ReplayBuffer a(4, SmallSpec()), b(4, SmallSpec());
  for (int id = 1; id <= 3; ++id) a.Insert(MakeEpisode(id, id), id);
  nn::TensorArchive archive;
  a.Save("replay", &archive);
  auto parsed = nn::TensorArchive::Parse(archive.Serialize());
  ASSERT_TRUE(parsed.ok());
  ASSERT_TRUE(b.Load("replay", *parsed).ok());
  Rng ra(9), rb(9);
  EpisodeBatch x, y;
  a.Sample(2, ra, &x);
  b.Sample(2, rb, &y);
  EXPECT_EQ(x.max_t, y.max_t);
  EXPECT_EQ(x.obs, y.obs);
  EXPECT_EQ(x.state, y.state);
  EXPECT_EQ(x.avail_actions, y.avail_actions);
  EXPECT_EQ(x.actions, y.actions);
  EXPECT_EQ(x.reward, y.reward);
  EXPECT_EQ(x.terminated, y.terminated);
  EXPECT_EQ(x.filled, y.filled);
  // The sample is two of the three episodes, not an empty batch that trivially matches.
  EXPECT_NE(x.reward[0], 0);
  EXPECT_NE(x.reward[0], x.reward[x.max_t]);
}

TEST(EpsilonScheduleTest, LinearThenFlat) {
  EpsilonSchedule s(1.0, 0.05, 50000);
  EXPECT_EQ(s.At(0), 1.0);
  EXPECT_NEAR(s.At(25000), 0.525, 1e-12);
  EXPECT_EQ(s.At(50000), 0.05);
  EXPECT_EQ(s.At(1000000), 0.05);
  EXPECT_EQ(EpsilonSchedule(1.0, 0.0, 0).At(0), 0.0);
}

}  // namespace
}  // namespace cadp
