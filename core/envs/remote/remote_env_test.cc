#include "core/envs/remote/remote_env.h"

#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "core/envs/environment.h"
#include "core/envs/registry.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

using ::testing::HasSubstr;

// A 2-agent, 3-action game: agents observe the step count, the state is (t, slot), and the
// episode ends after `length` steps with reward = sum of actions. Action 0 is always available;
// agent 1 loses action 2 after the first step. Records every command it received.
class FakeHost : public HostTransport {
 public:
  explicit FakeHost(int length = 3) : length_(length) {}

  // What the next reply does wrong (applied once).
  std::function<void(HostReply&)> corrupt;
  // Returned instead of a reply (applied once) when not OK.
  absl::Status fail_next;

  absl::Status Call(const HostCommand& command, absl::Duration deadline,
                    HostReply* reply) override {
    absl::MutexLock lock(&mu_);
    commands_.push_back(command);
    last_deadline_ = deadline;
    if (!fail_next.ok()) {
      absl::Status st = fail_next;
      fail_next = absl::OkStatus();
      return st;
    }
    int& t = t_[command.slot];
    HostReply r;
    r.command_id = command.id;
    if (command.kind == HostCommand::Kind::kReset) {
      t = 0;
    } else {
      ++t;
      for (int32_t a : command.actions) r.reward += a;
      r.terminated = t >= length_;
      r.info_values = {r.terminated && r.reward > 2 ? 1.0 : 0.0};
    }
    r.observations = {float(t), float(t)};
    r.state = {float(t), float(command.slot)};
    r.avail_actions = {1, 1, 1, 1, 1, uint8_t(t == 0 ? 1 : 0)};
    if (corrupt) {
      corrupt(r);
      corrupt = nullptr;
    }
    *reply = std::move(r);
    return absl::OkStatus();
  }

  std::vector<HostCommand> commands() {
    absl::MutexLock lock(&mu_);
    return commands_;
  }

 private:
  const int length_;
  absl::Mutex mu_;
  std::map<int, int> t_;
  std::vector<HostCommand> commands_;
  absl::Duration last_deadline_;
};

HostRegistration Coin(const std::string& name, int slots = 2) {
  HostRegistration r;
  r.name = name;
  r.spec.n_agents = 2;
  r.spec.n_actions = 3;
  r.spec.obs_size = 1;
  r.spec.state_size = 2;
  r.spec.episode_limit = 10;
  r.spec.unit_dim = 1;
  r.spec.step_info_keys = {"battle_won"};
  r.spec.win_key = "battle_won";
  r.slots = slots;
  return r;
}

TEST(RemoteEnvTest, ListedWithItsSpecWhileAttached) {
  auto host = std::make_shared<FakeHost>();
  {
    auto attached = AttachHost(Coin("remote/listed"), host);
    ASSERT_TRUE(attached.ok()) << attached.status();
    auto info = FindScenario("remote/listed");
    ASSERT_TRUE(info.ok()) << info.status();
    ASSERT_TRUE(info->spec.has_value());
    EXPECT_EQ(info->spec->n_actions, 3);
    EXPECT_EQ(info->spec->action_names,
              (std::vector<std::string>{"action_0", "action_1", "action_2"}));
    EXPECT_EQ((*attached)->registration().slots, 2);
  }
  EXPECT_EQ(FindScenario("remote/listed").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(MakeEnvironment("remote/listed", {}, 1).status().code(), absl::StatusCode::kNotFound);
}

TEST(RemoteEnvTest, PlaysAnEpisodeThroughTheHost) {
  auto host = std::make_shared<FakeHost>(/*length=*/2);
  auto attached = AttachHost(Coin("remote/play"), host);
  ASSERT_TRUE(attached.ok()) << attached.status();
  auto env = MakeEnvironment("remote/play", {}, /*seed=*/7);
  ASSERT_TRUE(env.ok()) << env.status();
  Environment& e = **env;
  e.Reset();
  ASSERT_TRUE(e.health().ok()) << e.health();
  EXPECT_EQ(e.AvailActions(), (std::vector<uint8_t>{1, 1, 1, 1, 1, 1}));
  auto r1 = e.Step({2, 2});
  ASSERT_TRUE(r1.ok()) << r1.status();
  EXPECT_EQ(r1->reward, 4.0f);
  EXPECT_FALSE(r1->terminated);
  EXPECT_EQ(e.Observations(), (std::vector<float>{1, 1}));
  // Agent 1 has lost action 2: the base class rejects it with the host's mask.
  auto bad = e.Step({0, 2});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("agent 1: action 2 (action_2) is not available"));
  auto r2 = e.Step({2, 1});
  ASSERT_TRUE(r2.ok()) << r2.status();
  EXPECT_TRUE(r2->terminated);
  EXPECT_TRUE(r2->info.Won(e.spec()));
  EXPECT_EQ(r2->info.episode_step, 2);
  EXPECT_EQ(e.Step({0, 0}).status().code(), absl::StatusCode::kFailedPrecondition);

  // Seeds: the first reset carries the construction seed, a plain Reset none, Reset(s) s.
  e.Reset();
  e.Reset(99);
  std::vector<std::optional<uint64_t>> seeds;
  std::vector<uint64_t> ids;
  for (const HostCommand& c : host->commands()) {
    ids.push_back(c.id);
    if (c.kind == HostCommand::Kind::kReset) seeds.push_back(c.seed);
  }
  EXPECT_EQ(seeds, (std::vector<std::optional<uint64_t>>{7, std::nullopt, 99}));
  ASSERT_EQ(ids.size(), 5u);  // the rejected step sent nothing
  for (size_t i = 1; i < ids.size(); ++i) EXPECT_EQ(ids[i], ids[0] + i);
}

TEST(RemoteEnvTest, SlotsAreLeasedAndGivenBack) {
  auto host = std::make_shared<FakeHost>();
  auto attached = AttachHost(Coin("remote/slots", /*slots=*/2), host);
  ASSERT_TRUE(attached.ok()) << attached.status();
  auto a = MakeEnvironment("remote/slots", {}, 1);
  auto b = MakeEnvironment("remote/slots", {}, 2);
  ASSERT_TRUE(a.ok() && b.ok());
  auto c = MakeEnvironment("remote/slots", {}, 3);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(c.status().message(), HasSubstr("all 2 slots"));
  (*a)->Reset();
  (*b)->Reset();
  EXPECT_EQ((*a)->State(), (std::vector<float>{0, 0}));
  EXPECT_EQ((*b)->State(), (std::vector<float>{0, 1}));
  a->reset();
  auto d = MakeEnvironment("remote/slots", {}, 4);
  ASSERT_TRUE(d.ok()) << d.status();
  (*d)->Reset();
  EXPECT_EQ((*d)->State(), (std::vector<float>{0, 0}));  // slot 0 again
}

TEST(RemoteEnvTest, RejectsBadRegistrations) {
  auto host = std::make_shared<FakeHost>();
  auto code = [&](HostRegistration r) { return AttachHost(std::move(r), host).status(); };
  EXPECT_EQ(code(Coin("coin")).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Coin("remote/")).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Coin("remote/a b")).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Coin("remote/x", /*slots=*/0)).code(), absl::StatusCode::kInvalidArgument);
  HostRegistration r = Coin("remote/x");
  r.spec.obs_size = 0;
  EXPECT_THAT(code(r).message(), HasSubstr("spec.obs_size"));
  r = Coin("remote/x");
  r.spec.unit_dim = 2;  // 2 x 2 agents > state_size 2
  EXPECT_THAT(code(r).message(), HasSubstr("unit_dim"));
  r = Coin("remote/x");
  r.spec.action_names = {"a", "b"};
  EXPECT_THAT(code(r).message(), HasSubstr("action_names has 2 entries, expected 3"));
  r = Coin("remote/x");
  r.spec.win_key = "won";
  EXPECT_THAT(code(r).message(), HasSubstr("win_key"));
  r = Coin("remote/x");
  r.command_timeout = absl::ZeroDuration();
  EXPECT_EQ(code(r).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FindScenario("remote/x").status().code(), absl::StatusCode::kNotFound);
}

TEST(RemoteEnvTest, SecondHostOfALiveName) {
  auto first = AttachHost(Coin("remote/twice"), std::make_shared<FakeHost>());
  ASSERT_TRUE(first.ok());
  auto same = AttachHost(Coin("remote/twice"), std::make_shared<FakeHost>());
  EXPECT_EQ(same.status().code(), absl::StatusCode::kAlreadyExists);
  HostRegistration other = Coin("remote/twice");
  other.spec.n_actions = 4;
  auto different = AttachHost(other, std::make_shared<FakeHost>());
  EXPECT_EQ(different.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(different.status().message(), HasSubstr("n_actions 3 != 4"));
}

// Each malformed reply is a fault naming the scenario and the slot; the episode ends, and the
// next reset (with a well-behaved reply) recovers.
TEST(RemoteEnvTest, MalformedRepliesAreFaults) {
  struct Case {
    std::string name;
    std::function<void(HostReply&)> corrupt;
    std::string message;
  };
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<Case> cases = {
      {"short obs", [](HostReply& r) { r.observations.pop_back(); },
       "observations has 1 values, expected 2"},
      {"long state", [](HostReply& r) { r.state.push_back(0); }, "state has 3 values"},
      {"mask size", [](HostReply& r) { r.avail_actions.pop_back(); }, "avail_actions has 5"},
      {"info size", [](HostReply& r) { r.info_values.clear(); }, "the step info has 0 values"},
      {"nan obs", [nan](HostReply& r) { r.observations[1] = nan; }, "observations not finite"},
      {"inf state", [](HostReply& r) { r.state[0] = std::numeric_limits<float>::infinity(); },
       "state not finite"},
      {"nan reward", [nan](HostReply& r) { r.reward = nan; }, "reward not finite"},
      {"empty mask", [](HostReply& r) { r.avail_actions = {1, 1, 1, 0, 0, 0}; },
       "agent 1 has no available action"},
      {"mask value", [](HostReply& r) { r.avail_actions[0] = 2; }, "not 0 or 1"},
      {"wrong command", [](HostReply& r) { r.command_id += 5; }, "the reply is to command"},
  };
  auto host = std::make_shared<FakeHost>(/*length=*/5);
  auto attached = AttachHost(Coin("remote/faults", /*slots=*/1), host);
  ASSERT_TRUE(attached.ok()) << attached.status();
  auto env = MakeEnvironment("remote/faults", {}, 1);
  ASSERT_TRUE(env.ok());
  Environment& e = **env;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    e.Reset();
    ASSERT_TRUE(e.health().ok()) << e.health();
    host->corrupt = c.corrupt;
    auto step = e.Step({0, 0});
    ASSERT_FALSE(step.ok());
    EXPECT_TRUE(IsEnvironmentFault(step.status())) << step.status();
    EXPECT_THAT(step.status().message(), HasSubstr("remote/faults slot 0: step"));
    EXPECT_THAT(step.status().message(), HasSubstr(c.message));
    EXPECT_TRUE(IsEnvironmentFault(e.health()));
    EXPECT_TRUE(e.needs_reset());
    // What callers may still read is harmless: zeros and only the no-op available.
    EXPECT_EQ(e.AvailActions(), (std::vector<uint8_t>{1, 0, 0, 1, 0, 0}));
    EXPECT_TRUE(IsEnvironmentFault(e.Step({0, 0}).status()));
  }
  // A malformed reset is a fault too, reported by health().
  host->corrupt = [](HostReply& r) { r.state.clear(); };
  e.Reset();
  EXPECT_TRUE(IsEnvironmentFault(e.health()));
  EXPECT_THAT(e.health().message(), HasSubstr("reset (command"));
  e.Reset();
  EXPECT_TRUE(e.health().ok());
}

TEST(RemoteEnvTest, DeadlinesAndLostHostsAreFaults) {
  auto host = std::make_shared<FakeHost>();
  HostRegistration reg = Coin("remote/deadline", 1);
  reg.command_timeout = absl::Milliseconds(250);
  auto attached = AttachHost(reg, host);
  ASSERT_TRUE(attached.ok());
  auto env = MakeEnvironment("remote/deadline", {}, 1);
  ASSERT_TRUE(env.ok());
  (*env)->Reset();
  host->fail_next = absl::DeadlineExceededError("transport's own words");
  auto step = (*env)->Step({0, 0});
  EXPECT_TRUE(IsEnvironmentFault(step.status()));
  EXPECT_THAT(step.status().message(),
              HasSubstr("did not answer within the command timeout of 250ms"));
  host->fail_next = absl::UnavailableError("the host's stream ended");
  (*env)->Reset();
  EXPECT_THAT((*env)->health().message(), HasSubstr("the host's stream ended"));
}

// A host goes away: its environments fault and keep their slots; a host with the same spec
// serves them again; one with another spec is refused while they live.
TEST(RemoteEnvTest, ReattachingResumesTheSameEnvironments) {
  auto host = std::make_shared<FakeHost>();
  auto attached = AttachHost(Coin("remote/again", 2), host);
  ASSERT_TRUE(attached.ok());
  std::vector<std::string> heard;
  const int listener = AddHostAttachListener([&](const std::string& n) { heard.push_back(n); });
  auto env = MakeEnvironment("remote/again", {}, 1);
  ASSERT_TRUE(env.ok());
  (*env)->Reset();
  ASSERT_TRUE((*env)->Step({1, 1}).ok());
  attached->reset();  // the host disconnects mid-episode
  EXPECT_EQ(FindScenario("remote/again").status().code(), absl::StatusCode::kNotFound);
  auto cut = (*env)->Step({1, 1});
  EXPECT_TRUE(IsEnvironmentFault(cut.status()));
  EXPECT_THAT(cut.status().message(), HasSubstr("remote/again slot 0"));
  EXPECT_THAT(cut.status().message(), HasSubstr("no host is connected"));

  HostRegistration other = Coin("remote/again", 2);
  other.spec.episode_limit = 11;
  auto refused = AttachHost(other, std::make_shared<FakeHost>());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("episode_limit 10 != 11"));
  EXPECT_THAT(refused.status().message(), HasSubstr("1 environment(s)"));

  auto second = std::make_shared<FakeHost>();
  auto again = AttachHost(Coin("remote/again", 3), second);  // more slots are fine
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(heard, (std::vector<std::string>{"remote/again"}));
  (*env)->Reset();
  EXPECT_TRUE((*env)->health().ok());
  EXPECT_TRUE((*env)->Step({1, 1}).ok());
  EXPECT_EQ(second->commands().size(), 2u);

  // Once nothing uses the name, another spec may take it.
  env->reset();
  again->reset();
  auto fresh = AttachHost(other, std::make_shared<FakeHost>());
  EXPECT_TRUE(fresh.ok()) << fresh.status();
  RemoveHostAttachListener(listener);
}

}  // namespace
}  // namespace cadp
