// A training run on a client-hosted scenario (core/envs/remote/) whose host faults mid-episode:
// the run pauses naming the slot, the cut episode is dropped (never counted, never stored), and
// the run continues once a host with the same spec is back.
#include <filesystem>
#include <memory>

#include "absl/synchronization/mutex.h"
#include "core/envs/remote/remote_env.h"
#include "core/runtime/presets.h"
#include "core/runtime/run.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr int kLength = 5;  // every episode lasts exactly kLength steps

// Two agents, two actions; the observation is the step count. Once armed, the host fails
// (UNAVAILABLE, as a lost stream) the step that would be step 3 of slot 0's episode.
class ChainHost : public HostTransport {
 public:
  void Arm() {
    absl::MutexLock lock(&mu_);
    armed_ = true;
  }
  bool fired() {
    absl::MutexLock lock(&mu_);
    return fired_;
  }

  absl::Status Call(const HostCommand& c, absl::Duration, HostReply* reply) override {
    absl::MutexLock lock(&mu_);
    int& t = t_[c.slot];
    if (c.kind == HostCommand::Kind::kStep) {
      if (armed_ && !fired_ && c.slot == 0 && t == 2) {
        fired_ = true;
        return absl::UnavailableError("the host's stream ended");
      }
      ++t;
    } else {
      t = 0;
    }
    HostReply r;
    r.command_id = c.id;
    r.observations = {float(t), float(t)};
    r.state = {float(t), 1};
    r.avail_actions = {1, 1, 1, 1};
    if (c.kind == HostCommand::Kind::kStep) {
      r.reward = c.actions[0] == 1 ? 1.0f : 0.0f;
      r.terminated = t >= kLength;
    }
    *reply = std::move(r);
    return absl::OkStatus();
  }

 private:
  absl::Mutex mu_;
  std::map<int, int> t_;
  bool armed_ = false, fired_ = false;
};

HostRegistration Chain() {
  HostRegistration r;
  r.name = "remote/chain";
  r.spec.n_agents = 2;
  r.spec.n_actions = 2;
  r.spec.obs_size = 1;
  r.spec.state_size = 2;
  r.spec.episode_limit = 10;
  r.slots = 3;
  return r;
}

TEST(RunHostedTest, AFaultPausesDropsTheCutEpisodeAndTheRunContinuesWithTheNextHost) {
  auto first = std::make_shared<ChainHost>();
  auto attached = AttachHost(Chain(), first);
  ASSERT_TRUE(attached.ok()) << attached.status();
  RunConfig c = *PresetConfig("vdn", "remote/chain");
  c.t_max = 1000;
  c.learner.batch_size = 4;
  c.learner.buffer_size = 32;
  c.agent.hidden_dim = 8;
  c.evaluation.test_interval = 100000;
  c.evaluation.test_episodes = 1;
  c.log_interval_t_env = 50;
  c.checkpoint.interval_t_env = 0;
  const fs::path dir = fs::path(::testing::TempDir()) / "cadp_run_hosted_test";
  fs::remove_all(dir);
  auto run = Run::Create("h", c, dir.string(), "vdn");
  ASSERT_TRUE(run.ok()) << run.status();
  ASSERT_TRUE((*run)->Start().ok());
  while ((*run)->status().t_env < 100) absl::SleepFor(absl::Milliseconds(5));
  first->Arm();
  const absl::Time deadline = absl::Now() + absl::Seconds(60);
  while ((*run)->status().state == RunState::kRunning && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  RunStatus s = (*run)->status();
  ASSERT_EQ(s.state, RunState::kPaused) << s.error;
  EXPECT_TRUE(first->fired());
  EXPECT_THAT(s.error, HasSubstr("by an environment fault: remote/chain slot 0: step"));
  EXPECT_THAT(s.error, HasSubstr("the host's stream ended"));
  // Only whole episodes count: the two steps of the cut one are not in t_env.
  EXPECT_EQ(s.t_env % kLength, 0) << s.t_env;
  EXPECT_EQ(s.t_env, s.episode * kLength);
  EXPECT_EQ((*run)->waiting_for_host(), "remote/chain");

  // The host leaves; another with the same spec comes; ResumeRun (the server's RunManager calls
  // it when the host registers) continues the run to its end.
  attached->reset();
  auto second = std::make_shared<ChainHost>();
  auto again = AttachHost(Chain(), second);
  ASSERT_TRUE(again.ok()) << again.status();
  ASSERT_TRUE((*run)->Resume().ok());
  EXPECT_EQ((*run)->waiting_for_host(), "");
  ASSERT_TRUE((*run)->Wait(absl::Seconds(120)));
  s = (*run)->status();
  EXPECT_EQ(s.state, RunState::kCompleted) << s.error;
  EXPECT_EQ(s.t_env % kLength, 0);
  EXPECT_GT(s.t_env, c.t_max);
  run->reset();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cadp
