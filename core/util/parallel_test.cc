#include "core/util/parallel.h"

#include <atomic>
#include <thread>
#include <vector>

#include "gtest/gtest.h"

namespace cadp {
namespace {

// Every shard runs exactly once, under any cap, also with several callers at once.
TEST(ParallelShardsTest, EveryShardRunsOnceUnderAnyCap) {
  const int saved = LearnerThreadCap();
  for (int cap : {1, 2, 4}) {
    SetLearnerThreadCap(cap);
    std::vector<std::thread> callers;
    std::vector<std::vector<int>> counts(3, std::vector<int>(7, 0));
    for (int c = 0; c < 3; ++c) {
      callers.emplace_back([&, c] {
        for (int round = 0; round < 20; ++round) {
          std::vector<std::atomic<int>> hits(7);
          ParallelShards(7, [&](int shard) { hits[shard].fetch_add(1); });
          for (int s = 0; s < 7; ++s) counts[c][s] += hits[s].load();
        }
      });
    }
    for (auto& t : callers) t.join();
    for (const auto& per_caller : counts) {
      for (int n : per_caller) EXPECT_EQ(n, 20) << "cap " << cap;
    }
  }
  SetLearnerThreadCap(saved);
}

// With a cap of 2 and no other caller, two shards that wait for each other both run at once
// (the helper thread is real), and a cap of 1 runs them on the calling thread alone.
TEST(ParallelShardsTest, UsesAHelperThreadWithinTheCap) {
  const int saved = LearnerThreadCap();
  SetLearnerThreadCap(2);
  std::atomic<int> arrived{0};
  std::vector<std::thread::id> ids(2);
  ParallelShards(2, [&](int shard) {
    ids[shard] = std::this_thread::get_id();
    arrived.fetch_add(1);
    while (arrived.load() < 2) std::this_thread::yield();  // needs the other shard running
  });
  EXPECT_NE(ids[0], ids[1]);
  SetLearnerThreadCap(1);
  ParallelShards(2, [&](int shard) { ids[shard] = std::this_thread::get_id(); });
  EXPECT_EQ(ids[0], std::this_thread::get_id());
  EXPECT_EQ(ids[1], std::this_thread::get_id());
  SetLearnerThreadCap(saved);
}

}  // namespace
}  // namespace cadp
