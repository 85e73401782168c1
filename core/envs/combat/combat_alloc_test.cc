// The hot path does not allocate: Step() and the Write* methods on preallocated buffers, resets
// included, for fixed and generated scenarios (a separate binary, since it replaces operator new).
#include <atomic>
#include <cstdlib>
#include <new>
#include <string>
#include <vector>

#include "core/envs/scripted.h"
#include "core/envs/registry.h"
#include "core/util/rng.h"
#include "gtest/gtest.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
// The replacement pair is malloc/free by construction; GCC cannot see that through inlining.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace cadp {
namespace {

TEST(CombatAllocTest, StepAndWritesDoNotAllocate) {
  // The football scenarios share this check (core/envs/football/football_env.h makes the same
  // promise).
  for (const char* name :
       {"combat/5m_vs_6m", "combat/corridor", "combat/MMM2", "combat/2c_vs_64zg",
        "combat/protoss_10_vs_11", "combat/terran_5_vs_5", "football/academy_3_vs_1_with_keeper",
        "football/academy_counterattack_easy"}) {
    SCOPED_TRACE(name);
    auto made = MakeEnvironment(name, EnvironmentOptions(), 1);
    ASSERT_TRUE(made.ok());
    Environment& env = **made;
    const EnvironmentSpec& s = env.spec();
    std::vector<float> obs(static_cast<size_t>(s.n_agents) * s.obs_size), state(s.state_size);
    std::vector<uint8_t> avail(static_cast<size_t>(s.n_agents) * s.n_actions);
    std::vector<int32_t> actions(s.n_agents);
    Rng rng(3);
    env.Reset();
    env.WriteAvailActions(absl::MakeSpan(avail));
    const long before = g_allocations.load();
    for (int step = 0; step < 400; ++step) {
      for (int i = 0; i < s.n_agents; ++i) {
        actions[i] = RandomAvailableAction(
            absl::MakeConstSpan(avail).subspan(static_cast<size_t>(i) * s.n_actions, s.n_actions),
            rng);
      }
      auto r = env.Step(actions);
      ASSERT_TRUE(r.ok());
      if (r->terminated || r->truncated) env.Reset();
      env.WriteObservations(absl::MakeSpan(obs));
      env.WriteState(absl::MakeSpan(state));
      env.WriteAvailActions(absl::MakeSpan(avail));
    }
    EXPECT_EQ(g_allocations.load() - before, 0);
  }
}

}  // namespace
}  // namespace cadp
