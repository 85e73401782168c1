#include "server/environment_pool.h"

#include <atomic>
#include <thread>

#include "gtest/gtest.h"

namespace cadp {
namespace {

TEST(EnvironmentPoolTest, CreateResetStepStatsClose) {
  EnvironmentPool pool(8);
  auto created = pool.Create("matrix/penalty", 2, 1, {}, false);
  ASSERT_TRUE(created.ok()) << created.status();
  ASSERT_EQ(created->env_ids.size(), 2u);
  EXPECT_EQ(created->spec.n_agents, 2);
  auto reset = pool.Reset(created->env_ids, {});
  ASSERT_TRUE(reset.ok());
  EXPECT_EQ(reset->observations.size(), 2u * 2 * 1);
  EXPECT_EQ(reset->avail_actions.size(), 2u * 2 * 3);
  auto step = pool.Step(created->env_ids, {0, 0, 0, 2});
  ASSERT_TRUE(step.ok()) << step.status();
  EXPECT_EQ(step->results[0].reward, 10);
  EXPECT_EQ(step->results[1].reward, -100);
  auto listing = pool.List({});
  ASSERT_TRUE(listing.ok());
  ASSERT_EQ(listing->size(), 2u);
  EXPECT_EQ((*listing)[0].counters.episodes, 1);
  EXPECT_EQ((*listing)[1].counters.return_sum, -100);
  EXPECT_EQ(*pool.Close(created->env_ids), 2);
  EXPECT_EQ(pool.size(), 0);
}

TEST(EnvironmentPoolTest, ErrorsAndAtomicity) {
  EnvironmentPool pool(3);
  EXPECT_EQ(pool.Create("matrix/nope", 1, 1, {}, false).status().code(),
            absl::StatusCode::kNotFound);
  auto created = pool.Create("matrix/penalty", 2, 1, {}, false);
  ASSERT_TRUE(created.ok());
  EXPECT_EQ(pool.Create("matrix/penalty", 2, 1, {}, false).status().code(),
            absl::StatusCode::kResourceExhausted);
  const auto& ids = created->env_ids;
  // Never reset.
  EXPECT_EQ(pool.Step(ids, {0, 0, 0, 0}).status().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(pool.Reset({ids[0]}, {}).ok());
  // ids[1] needs a reset: the whole batch is rejected and ids[0] is not stepped.
  EXPECT_EQ(pool.Step(ids, {0, 0, 0, 0}).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*pool.List({ids[0]}))[0].episode_step, 0);
  ASSERT_TRUE(pool.Reset(ids, {}).ok());
  EXPECT_EQ(pool.Step(ids, {0, 0, 0}).status().code(), absl::StatusCode::kInvalidArgument);
  auto bad = pool.Step(ids, {0, 0, 0, 3});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find(ids[1]), std::string::npos) << bad.status();
  EXPECT_EQ((*pool.List({ids[0]}))[0].episode_step, 0);
  EXPECT_EQ(pool.Step({ids[0], ids[0]}, {0, 0, 0, 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(pool.Step({"env-999"}, {0, 0}).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(pool.Reset(ids, {1}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(pool.Close({ids[0], "env-999"}).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(pool.size(), 2);
  EXPECT_EQ(pool.Frames(ids[0])->first.size(), 0u);  // matrix games have no units
}

TEST(EnvironmentPoolTest, ObserveReadsWithoutSteppingAndCountsResets) {
  EnvironmentPool pool(4);
  auto created = pool.Create("matrix/penalty", 2, 1, {}, false);
  ASSERT_TRUE(created.ok());
  const auto& ids = created->env_ids;
  EXPECT_EQ(pool.Observe(ids).status().code(), absl::StatusCode::kFailedPrecondition);
  auto reset = pool.Reset(ids, {});
  ASSERT_TRUE(reset.ok());
  auto seen = pool.Observe(ids);
  ASSERT_TRUE(seen.ok()) << seen.status();
  EXPECT_EQ(seen->scenario, "matrix/penalty");
  EXPECT_EQ(seen->observations, reset->observations);
  EXPECT_EQ(seen->avail_actions, reset->avail_actions);
  EXPECT_EQ(seen->resets, (std::vector<uint64_t>{1, 1}));
  EXPECT_EQ((*pool.List({ids[0]}))[0].episode_step, 0);
  ASSERT_TRUE(pool.Reset({ids[1]}, {}).ok());
  EXPECT_EQ(pool.Observe(ids)->resets, (std::vector<uint64_t>{1, 2}));
  // Other sizes in one batch: refused.
  auto other = pool.Create("combat/3m", 1, 1, {}, false);
  ASSERT_TRUE(other.ok());
  ASSERT_TRUE(pool.Reset(other->env_ids, {}).ok());
  EXPECT_EQ(pool.Observe({ids[0], other->env_ids[0]}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(pool.Observe({"env-999"}).status().code(), absl::StatusCode::kNotFound);
}

TEST(EnvironmentPoolTest, ConcurrentBatchesOnOverlappingEnvironments) {
  EnvironmentPool pool(4);
  auto created = pool.Create("matrix/climbing", 3, 1, {}, false);
  ASSERT_TRUE(created.ok());
  const auto& ids = created->env_ids;
  // Each call is atomic, but a Reset and the following Step of one thread are not: the other
  // thread may finish the shared one-step episode in between, and that Step is then refused
  // whole (FAILED_PRECONDITION) without changing any environment.
  std::atomic<int> shared_steps{0};
  auto work = [&](std::vector<std::string> batch) {
    for (int i = 0; i < 500; ++i) {
      ASSERT_TRUE(pool.Reset(batch, {}).ok());
      std::vector<int32_t> actions(batch.size() * 2, 1);
      auto step = pool.Step(batch, actions);
      if (step.ok()) {
        ++shared_steps;
      } else {
        ASSERT_EQ(step.status().code(), absl::StatusCode::kFailedPrecondition) << step.status();
      }
    }
  };
  std::thread a(work, std::vector<std::string>{ids[0], ids[1]});
  std::thread b(work, std::vector<std::string>{ids[2], ids[1]});
  a.join();
  b.join();
  // ids[1] finished exactly one episode per successful batch step, in either thread.
  EXPECT_EQ((*pool.List({ids[1]}))[0].counters.episodes, shared_steps.load());
  EXPECT_GT(shared_steps.load(), 0);
}

}  // namespace
}  // namespace cadp
