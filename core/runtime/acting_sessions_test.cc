#include "core/runtime/acting_sessions.h"

#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "core/agents/agent_network.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

constexpr int kAgents = 3, kActions = 4, kObs = 5, kHidden = 8;

std::shared_ptr<const Policy> MakePolicy(AgentKind kind) {
  AgentConfig config;
  config.kind = kind;
  config.hidden_dim = kHidden;
  config.attention_heads = 2;
  config.attention_embed_dim = 4;
  Rng rng(7);
  AgentNetwork<float> net(config, kAgents, kActions, kObs, &rng);
  return Policy::FromNetwork(net);
}

std::vector<float> Observations(int b, float shift) {
  std::vector<float> obs(static_cast<size_t>(b) * kAgents * kObs);
  for (size_t i = 0; i < obs.size(); ++i) obs[i] = std::sin(0.37f * i + shift);
  return obs;
}

// What Policy::Step alone gives for one step from (hidden, last_actions), greedy over all actions.
struct Expected {
  std::vector<float> q, hidden;
  std::vector<int32_t> actions;
};
Expected StepDirectly(const Policy& policy, const std::vector<float>& obs,
                      const std::vector<float>& hidden, const std::vector<int32_t>& last_actions) {
  const size_t rows = last_actions.size();
  Expected e;
  e.q.resize(rows * kActions);
  e.hidden.resize(rows * kHidden);
  EXPECT_TRUE(policy
                  .Step(ExecutionMode::kDecentralized, obs, last_actions, hidden,
                        absl::MakeSpan(e.hidden), absl::MakeSpan(e.q), {})
                  .ok());
  for (size_t r = 0; r < rows; ++r) {
    int best = 0;
    for (int j = 1; j < kActions; ++j)
      best = e.q[r * kActions + j] > e.q[r * kActions + best] ? j : best;
    e.actions.push_back(best);
  }
  return e;
}

ActInput SessionInput(const std::string& session, std::vector<float> obs, bool reset) {
  ActInput in;
  in.run_id = "run-1";
  in.session_id = session;
  in.reset = reset;
  in.observations = std::move(obs);
  in.return_q_values = true;
  return in;
}

ActInput EnvInput(std::vector<std::string> env_ids, std::vector<uint64_t> resets,
                  std::vector<float> obs) {
  ActInput in;
  in.run_id = "run-1";
  in.env_ids = std::move(env_ids);
  in.env_resets = std::move(resets);
  in.observations = std::move(obs);
  in.return_q_values = true;
  return in;
}

// A clock the test moves by hand.
struct FakeClock {
  absl::Time now = absl::FromUnixSeconds(1000);
  std::function<absl::Time()> Source() {
    return [this] { return now; };
  }
};

ActingSessions::Options Options(FakeClock* clock, int max_sessions = 100) {
  ActingSessions::Options options;
  options.session_ttl = absl::Seconds(10);
  options.max_sessions = max_sessions;
  options.clock = clock->Source();
  return options;
}

TEST(ActingSessionsTest, HiddenStateAndLastActionsCarryOverSteps) {
  auto policy = MakePolicy(AgentKind::kRnn);
  FakeClock clock;
  ActingSessions sessions(Options(&clock));
  const int b = 2, rows = b * kAgents;
  const auto obs1 = Observations(b, 0), obs2 = Observations(b, 1);

  auto first = sessions.Act(*policy, SessionInput("s", obs1, /*reset=*/true));
  ASSERT_TRUE(first.ok()) << first.status();
  const Expected e1 = StepDirectly(*policy, obs1, std::vector<float>(rows * kHidden, 0),
                                   std::vector<int32_t>(rows, -1));
  EXPECT_EQ(first->batch, b);
  EXPECT_EQ(first->actions, e1.actions);
  EXPECT_EQ(first->q_values, e1.q);
  EXPECT_TRUE(first->confidence.empty());

  // The second step starts from the first's hidden state and actions.
  auto second = sessions.Act(*policy, SessionInput("s", obs2, false));
  ASSERT_TRUE(second.ok()) << second.status();
  const Expected e2 = StepDirectly(*policy, obs2, e1.hidden, e1.actions);
  EXPECT_EQ(second->q_values, e2.q);
  EXPECT_EQ(second->actions, e2.actions);
  const Expected from_zero = StepDirectly(*policy, obs2, std::vector<float>(rows * kHidden, 0),
                                          std::vector<int32_t>(rows, -1));
  EXPECT_NE(second->q_values, from_zero.q) << "the state did not carry over";

  // reset starts a new episode: the first step's result again.
  auto again = sessions.Act(*policy, SessionInput("s", obs1, true));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->q_values, e1.q);
  EXPECT_EQ(sessions.sessions(), 1);
}

TEST(ActingSessionsTest, AnEnvironmentStateRestartsWhenItsResetCountChanges) {
  auto policy = MakePolicy(AgentKind::kRnn);
  FakeClock clock;
  ActingSessions sessions(Options(&clock));
  const auto obs = Observations(2, 0);
  const size_t per_env = kAgents * kObs;
  const std::vector<float> obs2(obs.begin() + per_env, obs.end());  // env-2's rows
  auto fresh = sessions.Act(*policy, EnvInput({"env-1", "env-2"}, {4, 9}, obs));
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  EXPECT_EQ(sessions.size(), 2);
  EXPECT_EQ(sessions.sessions(), 0);
  const Expected zero2 = StepDirectly(*policy, obs2, std::vector<float>(kAgents * kHidden, 0),
                                      std::vector<int32_t>(kAgents, -1));

  // Same reset count: env-1 continues; a new count: env-2 restarts, so its rows are the first
  // call's again.
  auto next = sessions.Act(*policy, EnvInput({"env-1", "env-2"}, {4, 10}, obs));
  ASSERT_TRUE(next.ok()) << next.status();
  const size_t half = kAgents * kActions;
  EXPECT_NE(std::vector<float>(next->q_values.begin(), next->q_values.begin() + half),
            std::vector<float>(fresh->q_values.begin(), fresh->q_values.begin() + half));
  EXPECT_EQ(std::vector<float>(next->q_values.begin() + half, next->q_values.end()), zero2.q);

  // Alone, env-2 keeps its own state: the second step after its reset.
  auto alone = sessions.Act(*policy, EnvInput({"env-2"}, {10}, obs2));
  ASSERT_TRUE(alone.ok()) << alone.status();
  EXPECT_EQ(alone->q_values, StepDirectly(*policy, obs2, zero2.hidden, zero2.actions).q);
}

TEST(ActingSessionsTest, AttentionDoesNotAdvanceTheState) {
  auto policy = MakePolicy(AgentKind::kCadp);
  FakeClock clock;
  ActingSessions sessions(Options(&clock));
  const auto obs = Observations(1, 0);
  ActInput in = SessionInput("s", obs, false);
  in.mode = ExecutionMode::kCentralized;
  // A session that does not exist yet is opened with zero state.
  auto before = sessions.Attention(*policy, in);
  ASSERT_TRUE(before.ok()) << before.status();
  EXPECT_EQ(sessions.sessions(), 1);
  EXPECT_EQ(before->confidence.size(), 1u * 2 * kAgents * kAgents);
  EXPECT_TRUE(before->actions.empty());
  for (int head = 0; head < 2; ++head) {
    for (int i = 0; i < kAgents; ++i) {
      float sum = 0;
      for (int j = 0; j < kAgents; ++j)
        sum += before->confidence[(head * kAgents + i) * kAgents + j];
      EXPECT_NEAR(sum, 1.0f, 1e-5f);  // a row of c_ij is a softmax
    }
  }
  auto again = sessions.Attention(*policy, in);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->confidence, before->confidence);

  in.return_confidence = true;
  auto acted = sessions.Act(*policy, in);
  ASSERT_TRUE(acted.ok()) << acted.status();
  EXPECT_EQ(acted->confidence, before->confidence);
  auto after = sessions.Attention(*policy, in);
  ASSERT_TRUE(after.ok());
  EXPECT_NE(after->confidence, before->confidence) << "Act should have advanced the state";

  auto rnn = MakePolicy(AgentKind::kRnn);
  EXPECT_EQ(sessions.Attention(*rnn, SessionInput("r", obs, true)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(sessions.sessions(), 1) << "a refused request opened a session";
}

TEST(ActingSessionsTest, IdleSessionsExpireAfterTheTtl) {
  auto policy = MakePolicy(AgentKind::kRnn);
  FakeClock clock;
  ActingSessions sessions(Options(&clock));
  const auto obs = Observations(1, 0);
  ASSERT_TRUE(sessions.Act(*policy, SessionInput("kept", obs, true)).ok());
  ASSERT_TRUE(sessions.Act(*policy, SessionInput("idle", obs, true)).ok());
  for (int i = 0; i < 3; ++i) {  // used every 8 s: outlives the 10 s TTL
    clock.now += absl::Seconds(8);
    ASSERT_TRUE(sessions.Act(*policy, SessionInput("kept", obs, false)).ok()) << i;
  }
  // idle was last used 24 s ago; any call, or a sweep, drops it.
  EXPECT_EQ(sessions.sessions(), 1);
  auto expired = sessions.Act(*policy, SessionInput("idle", obs, false));
  EXPECT_EQ(expired.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(expired.status().message().find("expired"), absl::string_view::npos);
  // Exactly the TTL idle is not yet expired; a moment more is.
  clock.now += absl::Seconds(10);
  sessions.Sweep([](const std::string&, const std::string&) { return false; });
  EXPECT_EQ(sessions.sessions(), 1);
  clock.now += absl::Milliseconds(1);
  sessions.Sweep([](const std::string&, const std::string&) { return false; });
  EXPECT_EQ(sessions.sessions(), 0);
  EXPECT_TRUE(sessions.Act(*policy, SessionInput("idle", obs, true)).ok()) << "reset reopens";
}

TEST(ActingSessionsTest, SessionsAreLimitedAndCanBeClosed) {
  auto policy = MakePolicy(AgentKind::kRnn);
  FakeClock clock;
  ActingSessions sessions(Options(&clock, /*max_sessions=*/2));
  const auto obs = Observations(1, 0);
  ASSERT_TRUE(sessions.Act(*policy, SessionInput("a", obs, true)).ok());
  ASSERT_TRUE(sessions.Act(*policy, SessionInput("b", obs, true)).ok());
  auto full = sessions.Act(*policy, SessionInput("c", obs, true));
  EXPECT_EQ(full.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(full.status().message().find("2 sessions are open"), absl::string_view::npos)
      << full.status();
  // Environments do not count against the session limit.
  EXPECT_TRUE(sessions.Act(*policy, EnvInput({"env-1"}, {1}, obs)).ok());
  EXPECT_TRUE(sessions.Act(*policy, SessionInput("a", obs, false)).ok());
  EXPECT_TRUE(sessions.CloseSession("run-1", "a").ok());
  EXPECT_EQ(sessions.CloseSession("run-1", "a").code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(sessions.CloseSession("run-2", "b").code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(sessions.Act(*policy, SessionInput("c", obs, true)).ok());
}

TEST(ActingSessionsTest, BadInputIsRefusedAndAdvancesNothing) {
  auto rnn = MakePolicy(AgentKind::kRnn);
  FakeClock clock;
  ActingSessions sessions(Options(&clock));
  const auto obs = Observations(2, 0);
  auto first = sessions.Act(*rnn, SessionInput("s", obs, true));
  ASSERT_TRUE(first.ok());
  const Expected e1 = StepDirectly(*rnn, obs, std::vector<float>(2 * kAgents * kHidden, 0),
                                   std::vector<int32_t>(2 * kAgents, -1));

  auto code = [&](ActInput in) { return sessions.Act(*rnn, in).status().code(); };
  const auto kInvalid = absl::StatusCode::kInvalidArgument;
  ActInput in = SessionInput("s", obs, false);
  in.epsilon = 1.5;
  EXPECT_EQ(code(in), kInvalid);
  in.epsilon = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(code(in), kInvalid);
  in = SessionInput("s", obs, false);
  in.env_ids = {"env-1", "env-2"};
  in.env_resets = {0, 0};
  EXPECT_EQ(code(in), kInvalid) << "both env_ids and a session";
  in = SessionInput("", obs, false);
  EXPECT_EQ(code(in), kInvalid) << "neither";
  in = EnvInput({"env-1", "env-2"}, {0, 0}, obs);
  in.reset = true;
  EXPECT_EQ(code(in), kInvalid) << "reset with environments";
  EXPECT_EQ(code(EnvInput({"env-1", "env-1"}, {0, 0}, obs)), kInvalid) << "a duplicate env";
  EXPECT_EQ(code(EnvInput({"env-1"}, {0}, obs)), kInvalid) << "2 environments' observations";
  EXPECT_EQ(code(SessionInput("s", std::vector<float>(obs.begin(), obs.end() - 1), false)),
            kInvalid);
  EXPECT_EQ(code(SessionInput("s", {}, false)), kInvalid);
  in = SessionInput("s", obs, false);
  in.avail_actions.assign(2 * kAgents * kActions - 1, 1);
  EXPECT_EQ(code(in), kInvalid);
  in.avail_actions.assign(2 * kAgents * kActions, 1);
  for (int j = 0; j < kActions; ++j) in.avail_actions[4 * kActions + j] = 0;  // agent 1 of env 1
  auto no_action = sessions.Act(*rnn, in);
  EXPECT_EQ(no_action.status().code(), kInvalid);
  EXPECT_NE(no_action.status().message().find("agent 1 of environment 1 has no action"),
            absl::string_view::npos)
      << no_action.status();
  // The session holds 2 environments; 1 without reset is a mistake, not a new episode.
  EXPECT_EQ(code(SessionInput("s", Observations(1, 0), false)), kInvalid);
  EXPECT_EQ(code(SessionInput("nobody", obs, false)), absl::StatusCode::kNotFound);
  in = SessionInput("s", obs, false);
  in.mode = ExecutionMode::kCentralized;
  EXPECT_EQ(code(in), absl::StatusCode::kFailedPrecondition) << "an RNN agent has no advice";

  // None of that moved the session: the next step is the second step.
  const auto obs2 = Observations(2, 1);
  auto second = sessions.Act(*rnn, SessionInput("s", obs2, false));
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->q_values, StepDirectly(*rnn, obs2, e1.hidden, e1.actions).q);
  EXPECT_EQ(sessions.sessions(), 1);
}

TEST(ActingSessionsTest, ActionsRespectTheMaskAndEpsilon) {
  auto policy = MakePolicy(AgentKind::kRnn);
  FakeClock clock;
  ActingSessions sessions(Options(&clock));
  ActInput in = SessionInput("s", Observations(4, 0), true);
  in.avail_actions.assign(4 * kAgents * kActions, 0);
  for (int row = 0; row < 4 * kAgents; ++row) in.avail_actions[row * kActions + row % 2 + 2] = 1;
  for (double epsilon : {0.0, 1.0}) {
    in.epsilon = epsilon;
    auto out = sessions.Act(*policy, in);
    ASSERT_TRUE(out.ok()) << out.status();
    for (int row = 0; row < 4 * kAgents; ++row) {
      EXPECT_EQ(out->actions[row], row % 2 + 2) << "row " << row << " epsilon " << epsilon;
    }
  }
}

// The strategies: greedy and epsilon-greedy pick what the selector does from the Q-values; the
// distribution comes back as action_probs (rows sum to 1, 0 off the mask); a policy of logits
// samples by default and has no Q-values to return; epsilon belongs to epsilon-greedy only.
TEST(ActingSessionsTest, SelectionStrategiesAndActionProbabilities) {
  auto values = MakePolicy(AgentKind::kRnn);
  FakeClock clock;
  ActingSessions sessions(Options(&clock));
  const int b = 2, rows = b * kAgents;
  ActInput in = SessionInput("s", Observations(b, 0), true);
  in.avail_actions.assign(rows * kActions, 1);
  for (int row = 0; row < rows; ++row) in.avail_actions[row * kActions + row % kActions] = 0;
  in.return_action_probs = true;
  in.selection = ActionSelection::kGreedy;
  auto greedy = sessions.Act(*values, in);
  ASSERT_TRUE(greedy.ok()) << greedy.status();
  ASSERT_EQ(greedy->action_probs.size(), static_cast<size_t>(rows * kActions));
  for (int row = 0; row < rows; ++row) {
    const float* q = &greedy->q_values[row * kActions];
    const float* p = &greedy->action_probs[row * kActions];
    EXPECT_EQ(greedy->actions[row], GreedyAction(q, &in.avail_actions[row * kActions], kActions));
    EXPECT_EQ(p[greedy->actions[row]], 1.0f);
    EXPECT_EQ(p[row % kActions], 0.0f);
  }

  in.reset = true;
  in.selection = ActionSelection::kSample;
  auto sampled = sessions.Act(*values, in);
  ASSERT_TRUE(sampled.ok()) << sampled.status();
  for (int row = 0; row < rows; ++row) {
    const float* q = &sampled->q_values[row * kActions];
    const float* p = &sampled->action_probs[row * kActions];
    double sum = 0, z = 0;
    for (int j = 0; j < kActions; ++j) {
      sum += p[j];
      if (j != row % kActions) z += std::exp(q[j]);
    }
    EXPECT_NEAR(sum, 1.0, 1e-5);
    EXPECT_EQ(p[row % kActions], 0.0f);
    EXPECT_NE(sampled->actions[row], row % kActions);
    const int other = (row + 1) % kActions;  // an available action: the softmax of Q
    EXPECT_NEAR(p[other], std::exp(q[other]) / z, 1e-5);
  }
  in.epsilon = 0.2;
  EXPECT_EQ(sessions.Act(*values, in).status().code(), absl::StatusCode::kInvalidArgument);

  // A policy of logits: sampling unless told otherwise, and no Q-values.
  AgentConfig config = values->config();
  auto logits = Policy::Create(config, values->input_layout(), values->tensors(),
                               ActionOutput::kLogits);
  ASSERT_TRUE(logits.ok()) << logits.status();
  ActInput by_default = SessionInput("l", Observations(b, 0), true);
  EXPECT_EQ(sessions.Act(**logits, by_default).status().code(),
            absl::StatusCode::kFailedPrecondition);  // return_q_values on logits
  by_default.return_q_values = false;
  by_default.return_action_probs = true;
  auto drawn = sessions.Act(**logits, by_default);
  ASSERT_TRUE(drawn.ok()) << drawn.status();
  // Same weights, so the softmax of these logits is what the value policy's sampling gave.
  for (size_t k = 0; k < drawn->action_probs.size(); ++k) {
    const int row = static_cast<int>(k) / kActions;
    if (static_cast<int>(k) % kActions == row % kActions) continue;  // masked there, not here
    EXPECT_GT(drawn->action_probs[k], 0.0f);
  }
  EXPECT_TRUE(drawn->q_values.empty());
}

TEST(ActingSessionsTest, SweepDropsStatesWhoseEnvironmentOrRunIsGoneAtMostOnceASecond) {
  auto policy = MakePolicy(AgentKind::kRnn);
  FakeClock clock;
  ActingSessions sessions(Options(&clock));
  const auto obs = Observations(1, 0);
  ASSERT_TRUE(sessions.Act(*policy, EnvInput({"env-1"}, {1}, obs)).ok());
  ASSERT_TRUE(sessions.Act(*policy, EnvInput({"env-2"}, {1}, obs)).ok());
  ASSERT_TRUE(sessions.Act(*policy, SessionInput("s", obs, true)).ok());
  std::vector<std::string> asked;
  auto env1_gone = [&](const std::string& run_id, const std::string& env_id) {
    EXPECT_EQ(run_id, "run-1");
    asked.push_back(env_id);
    return env_id == "env-1";
  };
  sessions.Sweep(env1_gone);
  EXPECT_EQ(asked.size(), 3u);  // the session too (with an empty env_id): its run may be gone
  EXPECT_EQ(sessions.size(), 2);
  asked.clear();
  sessions.Sweep([&](const std::string&, const std::string& env_id) {
    asked.push_back(env_id);
    return true;
  });
  EXPECT_TRUE(asked.empty()) << "a second full sweep within a second";
  clock.now += absl::Seconds(1);
  sessions.Sweep([](const std::string&, const std::string&) { return true; });
  EXPECT_EQ(sessions.size(), 0);
}

TEST(ActingSessionsTest, OverlappingConcurrentCallsNeitherDeadlockNorRace) {
  auto policy = MakePolicy(AgentKind::kCadp);
  ActingSessions::Options options;  // the real clock
  ActingSessions sessions(options);
  const auto obs = Observations(2, 0);
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  absl::Mutex first_mu;
  std::string first_error;  // the first refusal's status, for the failure message
  const auto fail = [&](const absl::Status& st) {
    ++failures;
    absl::MutexLock lock(&first_mu);
    if (first_error.empty()) first_error = st.ToString();
  };
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      // Opposite orders of the same two environments, and a session per thread.
      const std::vector<std::string> ids = t % 2 ? std::vector<std::string>{"env-1", "env-2"}
                                                 : std::vector<std::string>{"env-2", "env-1"};
      for (int i = 0; i < 200; ++i) {
        ActInput in = EnvInput(ids, {0, 0}, obs);
        in.mode = ExecutionMode::kCentralized;
        in.epsilon = 0.5;
        if (auto r = sessions.Act(*policy, in); !r.ok()) fail(r.status());
        if (auto r = sessions.Act(*policy, SessionInput(absl::StrCat("s", t), obs, i == 0));
            !r.ok()) {
          fail(r.status());
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0) << first_error;
  EXPECT_EQ(sessions.size(), 2 + 4);
}

}  // namespace
}  // namespace cadp
