// The conformance harness: every registered scenario must pass these checks (spec consistency,
// reset/step shapes, availability rules, SMAC's time-limit semantics, determinism for a seed,
// random valid play to the end, and rejection of bad actions without changing the environment).
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "core/envs/registry.h"
#include "core/util/rng.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

std::vector<int32_t> RandomValidActions(const Environment& env, Rng& rng) {
  const EnvironmentSpec& s = env.spec();
  std::vector<uint8_t> avail = env.AvailActions();
  std::vector<int32_t> actions(s.n_agents);
  for (int i = 0; i < s.n_agents; ++i) {
    std::vector<int32_t> choices;
    for (int a = 0; a < s.n_actions; ++a) {
      if (avail[i * s.n_actions + a]) choices.push_back(a);
    }
    actions[i] = choices[rng.UniformInt(choices.size())];
  }
  return actions;
}

class ConformanceTest : public ::testing::TestWithParam<std::string> {
 protected:
  std::unique_ptr<Environment> Make(uint64_t seed) {
    auto env = MakeEnvironment(GetParam(), EnvironmentOptions(), seed);
    EXPECT_TRUE(env.ok()) << env.status();
    return env.ok() ? std::move(env).value() : nullptr;
  }

  // Checks the shapes and rules of the current step.
  void CheckStep(const Environment& env) {
    const EnvironmentSpec& s = env.spec();
    std::vector<float> obs = env.Observations();
    std::vector<float> state = env.State();
    std::vector<uint8_t> avail = env.AvailActions();
    for (float v : obs) ASSERT_TRUE(std::isfinite(v));
    for (float v : state) ASSERT_TRUE(std::isfinite(v));
    for (int i = 0; i < s.n_agents; ++i) {
      int n_avail = 0;
      for (int a = 0; a < s.n_actions; ++a) {
        uint8_t m = avail[i * s.n_actions + a];
        ASSERT_TRUE(m == 0 || m == 1);
        n_avail += m;
      }
      ASSERT_GE(n_avail, 1) << "agent " << i << " has no available action";
      // SMAC's rule: no-op is the dead agents' action and then their only one.
      if (s.action_names[0] == "no-op" && avail[i * s.n_actions] == 1) {
        ASSERT_EQ(n_avail, 1) << "agent " << i << ": no-op available beside other actions";
      }
    }
  }
};

TEST_P(ConformanceTest, SpecIsConsistent) {
  auto env = Make(1);
  ASSERT_NE(env, nullptr);
  const EnvironmentSpec& s = env->spec();
  EXPECT_GT(s.n_agents, 0);
  EXPECT_GT(s.n_actions, 0);
  EXPECT_GT(s.obs_size, 0);
  EXPECT_GT(s.state_size, 0);
  EXPECT_GT(s.episode_limit, 0);
  EXPECT_GT(s.unit_dim, 0);
  EXPECT_LE(s.n_agents * s.unit_dim, s.state_size);
  EXPECT_EQ(static_cast<int>(s.obs_feature_names.size()), s.obs_size);
  EXPECT_EQ(static_cast<int>(s.state_feature_names.size()), s.state_size);
  EXPECT_EQ(static_cast<int>(s.action_names.size()), s.n_actions);
  for (const auto& n : s.obs_feature_names) EXPECT_FALSE(n.empty());
  for (const auto& n : s.state_feature_names) EXPECT_FALSE(n.empty());
  auto info = FindScenario(GetParam());
  ASSERT_TRUE(info.ok());
  EXPECT_FALSE(info->description.empty());
}

TEST_P(ConformanceTest, StepBeforeResetFails) {
  auto env = Make(1);
  ASSERT_NE(env, nullptr);
  std::vector<int32_t> actions(env->spec().n_agents, 0);
  EXPECT_EQ(env->Step(actions).status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST_P(ConformanceTest, RandomPlayEndsWithinTheLimitWithValidShapes) {
  auto env = Make(3);
  ASSERT_NE(env, nullptr);
  const EnvironmentSpec& s = env->spec();
  Rng rng(17);
  for (int episode = 0; episode < 3; ++episode) {
    env->Reset();
    CheckStep(*env);
    bool done = false;
    int steps = 0;
    while (!done) {
      auto r = env->Step(RandomValidActions(*env, rng));
      ASSERT_TRUE(r.ok()) << r.status();
      ++steps;
      ASSERT_LE(steps, s.episode_limit);
      ASSERT_TRUE(std::isfinite(r->reward));
      EXPECT_EQ(r->info.episode_step, steps);
      ASSERT_EQ(r->info.values.size(), s.step_info_keys.size());
      EXPECT_GE(r->info.Value(s, "dead_allies"), 0);
      EXPECT_LE(r->info.Value(s, "dead_allies"), s.n_agents);
      EXPECT_GE(r->info.Value(s, "dead_enemies"), 0);
      if (!s.win_key.empty()) {
        EXPECT_NE(std::find(s.step_info_keys.begin(), s.step_info_keys.end(), s.win_key),
                  s.step_info_keys.end());
      }
      CheckStep(*env);
      // Time-limit semantics (default options: continuing_episode off, so SMAC never sets
      // info.episode_limit).
      EXPECT_FALSE(r->info.episode_limit);
      if (r->truncated) {
        EXPECT_EQ(steps, s.episode_limit);
        EXPECT_TRUE(r->terminated);
        EXPECT_FALSE(r->info.Won(s));
      }
      done = r->terminated || r->truncated;
    }
    // Stepping past the end is a state error and changes nothing.
    std::vector<int32_t> noop(s.n_agents, 0);
    EXPECT_EQ(env->Step(noop).status().code(), absl::StatusCode::kFailedPrecondition);
  }
}

TEST_P(ConformanceTest, DeterministicForASeed) {
  auto a = Make(5), b = Make(5);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  Rng rng_a(9), rng_b(9);
  for (int episode = 0; episode < 2; ++episode) {
    a->Reset();
    b->Reset();
    bool done = false;
    while (!done) {
      ASSERT_EQ(a->Observations(), b->Observations());
      ASSERT_EQ(a->State(), b->State());
      ASSERT_EQ(a->AvailActions(), b->AvailActions());
      auto ra = a->Step(RandomValidActions(*a, rng_a));
      auto rb = b->Step(RandomValidActions(*b, rng_b));
      ASSERT_TRUE(ra.ok() && rb.ok());
      ASSERT_EQ(ra->reward, rb->reward);
      ASSERT_EQ(ra->terminated, rb->terminated);
      done = ra->terminated || ra->truncated;
    }
  }
  // Reset(seed) restarts the stream: the same first step as a fresh environment with that seed.
  auto c = Make(11);
  ASSERT_NE(c, nullptr);
  c->Reset();
  a->Reset(11);
  EXPECT_EQ(a->Observations(), c->Observations());
  EXPECT_EQ(a->State(), c->State());
}

TEST_P(ConformanceTest, BadActionsAreRejectedWithoutChangingTheEnvironment) {
  auto env = Make(2);
  ASSERT_NE(env, nullptr);
  const EnvironmentSpec& s = env->spec();
  env->Reset();
  const std::vector<float> obs = env->Observations();
  const std::vector<float> state = env->State();
  std::vector<int32_t> too_few(s.n_agents - 1, 0);
  EXPECT_EQ(env->Step(too_few).status().code(), absl::StatusCode::kInvalidArgument);
  Rng rng(1);
  std::vector<int32_t> actions = RandomValidActions(*env, rng);
  actions.back() = s.n_actions;  // out of range
  EXPECT_EQ(env->Step(actions).status().code(), absl::StatusCode::kInvalidArgument);
  actions.back() = -1;
  EXPECT_EQ(env->Step(actions).status().code(), absl::StatusCode::kInvalidArgument);
  std::vector<uint8_t> avail = env->AvailActions();
  for (int a = 0; a < s.n_actions; ++a) {
    if (!avail[a]) {  // agent 0, an unavailable action
      actions = RandomValidActions(*env, rng);
      actions[0] = a;
      auto r = env->Step(actions);
      EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
      EXPECT_NE(r.status().message().find("agent 0"), std::string::npos) << r.status();
      break;
    }
  }
  EXPECT_EQ(env->Observations(), obs);
  EXPECT_EQ(env->State(), state);
  EXPECT_EQ(env->episode_step(), 0);
}

std::vector<std::string> AllScenarioNames() {
  std::vector<std::string> names;
  for (const ScenarioInfo& info : ListScenarios()) names.push_back(info.name);
  return names;
}

std::string TestName(const ::testing::TestParamInfo<std::string>& info) {
  std::string n = info.param;
  for (char& c : n) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return n;
}

INSTANTIATE_TEST_SUITE_P(AllScenarios, ConformanceTest, ::testing::ValuesIn(AllScenarioNames()),
                         TestName);

}  // namespace
}  // namespace cadp
