#include "core/runtime/run.h"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <sstream>
#include <thread>

#include "absl/synchronization/notification.h"
#include "core/envs/registry.h"
#include "core/nn/serialize.h"
#include "core/runtime/presets.h"
#include "core/util/file_size_limit.h"
#include "core/util/parallel.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {
namespace fs = std::filesystem;

// A small, fast CADP-QMIX run on combat/3m.
RunConfig SmallConfig(int64_t t_max) {
  RunConfig c = *PresetConfig("qmix_cadp", "combat/3m");
  c.t_max = t_max;
  c.learner.batch_size = 4;
  c.learner.buffer_size = 64;
  c.learner.target_update_interval_episodes = 10;
  c.agent.hidden_dim = 16;
  c.agent.attention_embed_dim = 8;
  c.agent.attention_heads = 2;
  c.mixer.Set("qmix", "embed_dim", 8);
  c.evaluation.test_interval = 500;
  c.evaluation.test_episodes = 2;
  c.pruning.start_t_env = 600;
  c.log_interval_t_env = 1;  // a record per iteration: every learner step is compared
  c.checkpoint.interval_t_env = 400;
  c.checkpoint.keep = 20;
  c.learner.threads = 1;  // tests run one learner thread unless they test threading
  return c;
}

// Calls f on a thread of its own and returns its wall time. A call still running after `deadline`
// is a hang: the test binary aborts with `what` (CTest reports the failure) instead of waiting
// forever.
absl::Duration ReturnsWithin(absl::Duration deadline, const char* what,
                             const std::function<void()>& f) {
  absl::Notification done;
  const absl::Time start = absl::Now();
  std::thread call([&] {
    f();
    done.Notify();
  });
  if (!done.WaitForNotificationWithTimeout(deadline)) {
    std::cerr << what << " did not return within " << deadline << "\n";
    std::abort();
  }
  call.join();
  return absl::Now() - start;
}

// Polls `condition` until it holds (true) or `deadline` passes (false).
bool WaitUntil(absl::Duration deadline, const std::function<bool()>& condition) {
  const absl::Time end = absl::Now() + deadline;
  while (!condition()) {
    if (absl::Now() > end) return false;
    absl::SleepFor(absl::Milliseconds(5));
  }
  return true;
}

std::string TempDir(const std::string& name) {
  const fs::path p = fs::path(::testing::TempDir()) / ("cadp_run_test_" + name);
  fs::remove_all(p);
  return p.string();
}

TEST(RunTest, TrainsToTMaxWithTheMetricsSchema) {
  auto run = Run::Create("r1", SmallConfig(1200), TempDir("schema"), "qmix_cadp");
  ASSERT_TRUE(run.ok()) << run.status();
  ASSERT_TRUE((*run)->Start().ok());
  ASSERT_TRUE((*run)->Wait(absl::Minutes(5)));
  const RunStatus s = (*run)->status();
  EXPECT_EQ(s.state, RunState::kCompleted) << s.error;
  EXPECT_GT(s.t_env, 1200);
  EXPECT_EQ(s.phase, Phase::kPruning);  // passed start_t_env = 600
  const std::vector<Json> metrics = (*run)->Metrics();
  ASSERT_FALSE(metrics.empty());
  bool saw_test = false, saw_learner = false;
  for (const Json& r : metrics) {
    for (const char* key :
         {"t_env", "episode", "phase", "epsilon", "train_return_mean", "train_battle_won_mean",
          "train_ep_length_mean", "env_steps_per_s", "learner_steps_per_s"}) {
      EXPECT_FALSE(r[key].is_null()) << key;
    }
    if (!r["td_loss"].is_null()) {
      saw_learner = true;
      for (const char* key :
           {"pruning_loss", "grad_norm", "q_taken_mean", "target_mean", "self_confidence"}) {
        EXPECT_FALSE(r[key].is_null()) << key;
      }
    }
    if (!r["test_c_battle_won_mean"].is_null()) {
      saw_test = true;
      EXPECT_FALSE(r["test_d_battle_won_mean"].is_null());
      EXPECT_FALSE(r["test_c_return_mean"].is_null());
      EXPECT_FALSE(r["test_d_return_mean"].is_null());
    }
  }
  EXPECT_TRUE(saw_learner);
  EXPECT_TRUE(saw_test);
  EXPECT_TRUE(fs::exists(fs::path((*run)->run_dir()) / "config.json"));
  EXPECT_TRUE(fs::exists(fs::path((*run)->run_dir()) / "status.json"));
  // The pruning loss was on after the switch.
  EXPECT_EQ(metrics.back()["phase"].string(), "pruning");
}

// The bit-exact continuation of design section 6: with the replay buffer in the checkpoint, a run
// restored from a checkpoint produces exactly the learner losses of the run that never stopped.
// Every logged value is compared but the wall-clock speeds.
void ExpectRestoredRunIsBitIdentical(RunConfig c, const std::string& preset,
                                     const std::string& tag,
                                     const std::string& learner_key = "grad_norm") {
  c.checkpoint.include_replay = true;
  const std::string dir_a = TempDir("exact_a" + tag), dir_b = TempDir("exact_b" + tag);
  auto a = Run::Create("a", c, dir_a, preset);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE((*a)->Start().ok());
  ASSERT_TRUE((*a)->Wait(absl::Minutes(5)));
  ASSERT_EQ((*a)->status().state, RunState::kCompleted) << (*a)->status().error;
  // A copy of the run directory, rewound to the checkpoint after 800 steps.
  fs::copy(dir_a, dir_b, fs::copy_options::recursive);
  auto b = Run::Open("b", dir_b);
  ASSERT_TRUE(b.ok()) << b.status();
  int64_t restore_t = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(dir_b) / "checkpoints")) {
    const int64_t t = std::stoll(entry.path().stem().string());
    if (t >= 800 && (restore_t == 0 || t < restore_t)) restore_t = t;
  }
  ASSERT_GT(restore_t, 0);
  ASSERT_TRUE((*b)->Restore(restore_t).ok());
  EXPECT_EQ((*b)->status().state, RunState::kPaused);
  EXPECT_EQ((*b)->status().t_env, restore_t);
  ASSERT_TRUE((*b)->Resume().ok());
  ASSERT_TRUE((*b)->Wait(absl::Minutes(5)));
  ASSERT_EQ((*b)->status().state, RunState::kCompleted);
  const std::vector<Json> ma = (*a)->Metrics(restore_t + 1), mb = (*b)->Metrics(restore_t + 1);
  ASSERT_EQ(ma.size(), mb.size());
  ASSERT_GT(ma.size(), 10u);
  int compared = 0, learner_records = 0;
  for (size_t i = 0; i < ma.size(); ++i) {
    EXPECT_EQ(ma[i]["t_env"].number(), mb[i]["t_env"].number());
    ASSERT_EQ(ma[i].members().size(), mb[i].members().size())
        << "at t_env " << ma[i]["t_env"].number();
    for (const auto& [key, value] : ma[i].members()) {
      if (key == "env_steps_per_s" || key == "learner_steps_per_s" ||
          value.type() != Json::Type::kNumber) {
        continue;
      }
      EXPECT_EQ(value.number(), mb[i][key].number())
          << key << " at t_env " << ma[i]["t_env"].number();
      ++compared;
    }
    if (!ma[i][learner_key].is_null()) ++learner_records;
  }
  EXPECT_GT(compared, 50);
  EXPECT_GT(learner_records, 5);
}

TEST(RunTest, RestoredFromACheckpointWithReplayIsBitIdentical) {
  ExpectRestoredRunIsBitIdentical(SmallConfig(1400), "qmix_cadp", "1");
}

// The same with the learner step on two threads (learner.threads = 2; shards of the batch).
TEST(RunTest, TwoLearnerThreadsRestoredFromACheckpointAreBitIdentical) {
  RunConfig c = SmallConfig(1400);
  c.learner.threads = 2;
  ExpectRestoredRunIsBitIdentical(c, "qmix_cadp", "2");
}

// The other value-decomposition presets at the same small sizes: each trains to t_max with its own
// loss terms in metrics.jsonl, and continues bit-exactly from a checkpoint.
TEST(RunTest, WeightedQmixAndQtranTrainLogTheirLossesAndRestoreBitIdentically) {
  for (const char* preset : {"ow_qmix", "cw_qmix", "qtran"}) {
    SCOPED_TRACE(preset);
    RunConfig c = SmallConfig(1400);
    RunConfig p = *PresetConfig(preset, "combat/3m");
    c.agent.kind = p.agent.kind;
    c.mixer = p.mixer;
    c.mixer.Set("qmix", "embed_dim", 8);
    c.learner.name = p.learner.name;
    c.learner.optimizer = p.learner.optimizer;
    c.learner.wqmix = p.learner.wqmix;
    c.learner.wqmix.central_embed_dim = 16;
    c.learner.wqmix.central_hidden_dim = 8;
    c.learner.qtran = p.learner.qtran;
    c.learner.qtran.embed_dim = 8;
    ExpectRestoredRunIsBitIdentical(c, preset, preset);
    auto run = Run::Open(
        "a", (fs::path(::testing::TempDir()) / (std::string("cadp_run_test_exact_a") + preset))
                 .string());
    ASSERT_TRUE(run.ok()) << run.status();
    const std::vector<std::string> keys =
        std::string(preset) == "qtran"
            ? std::vector<std::string>{"loss",      "td_loss",      "opt_loss",    "nopt_loss",
                                       "grad_norm", "q_taken_mean", "target_mean", "v_mean"}
            : std::vector<std::string>{"loss",        "qmix_loss",    "central_loss",
                                       "grad_norm",   "q_taken_mean", "central_q_taken_mean",
                                       "target_mean", "weight_mean"};
    bool saw_learner = false, saw_test = false;
    for (const Json& r : (*run)->Metrics()) {
      EXPECT_TRUE(r["pruning_loss"].is_null() && r["self_confidence"].is_null());
      if (!r["grad_norm"].is_null()) {
        saw_learner = true;
        for (const std::string& key : keys) EXPECT_FALSE(r[key].is_null()) << key;
      }
      saw_test = saw_test || !r["test_battle_won_mean"].is_null();
    }
    EXPECT_TRUE(saw_learner);
    EXPECT_TRUE(saw_test);
  }
}

// MAPPO's runs: the on-policy metrics by name, both CADP forwards evaluated, and a restore from a
// checkpoint taken with the training environments in the middle of their episodes (replayed from
// each episode's start) continues bit-identically.
TEST(RunTest, MappoTrainsLogsItsLossesAndRestoresBitIdenticallyMidEpisode) {
  for (const char* preset : {"mappo", "mappo_cadp"}) {
    SCOPED_TRACE(preset);
    RunConfig c = SmallConfig(2600);  // a record per 100-step iteration: 18 after the restore
    RunConfig p = *PresetConfig(preset, "combat/3m");
    c.agent = p.agent;
    c.agent.hidden_dim = 16;
    c.agent.attention_embed_dim = 8;
    c.agent.attention_heads = 2;
    c.mixer = p.mixer;
    c.learner.name = p.learner.name;
    c.learner.ppo = p.learner.ppo;
    c.learner.ppo.rollout_length = 50;  // 100 steps per iteration: checkpoints cut episodes
    c.learner.ppo.epochs = 2;
    c.runner.parallel_envs = 2;
    c.pruning.alpha = p.pruning.alpha;
    ExpectRestoredRunIsBitIdentical(c, preset, preset, "policy_loss");
    auto run = Run::Open(
        "a", (fs::path(::testing::TempDir()) / (std::string("cadp_run_test_exact_a") + preset))
                 .string());
    ASSERT_TRUE(run.ok()) << run.status();
    const bool cadp = std::string(preset) == "mappo_cadp";
    bool saw_learner = false, saw_test = false, saw_pruning = false;
    for (const Json& r : (*run)->Metrics()) {
      if (!r["policy_loss"].is_null()) {
        saw_learner = true;
        for (const char* key : {"value_loss", "entropy", "ratio", "approx_kl", "clip_fraction",
                                "actor_grad_norm", "critic_grad_norm"}) {
          EXPECT_FALSE(r[key].is_null()) << key;
        }
        EXPECT_EQ(r["self_confidence"].is_null(), !cadp);
        saw_pruning = saw_pruning || r["phase"].string() == "pruning";
      }
      // CADP(D) is evaluated beside CADP(C) (design section 2).
      if (!r[cadp ? "test_d_battle_won_mean" : "test_battle_won_mean"].is_null()) {
        saw_test = true;
        EXPECT_EQ(r["test_c_battle_won_mean"].is_null(), !cadp);
      }
    }
    EXPECT_TRUE(saw_learner);
    EXPECT_TRUE(saw_test);
    EXPECT_EQ(saw_pruning, cadp);
  }
}

// learner.threads 0 is resolved when the run is created (to the learner thread cap) and stored
// in config.json, so that a restore elsewhere uses the same count.
TEST(RunTest, LearnerThreadsAreResolvedAtCreateAndStored) {
  RunConfig c = SmallConfig(100);
  c.learner.threads = 0;
  const int cap = LearnerThreadCap();
  SetLearnerThreadCap(3);
  const std::string dir = TempDir("threads");
  auto run = Run::Create("t", c, dir, "qmix_cadp");
  SetLearnerThreadCap(cap);
  ASSERT_TRUE(run.ok()) << run.status();
  EXPECT_EQ((*run)->config().learner.threads, 3);
  run->reset();
  auto opened = Run::Open("t", dir);
  ASSERT_TRUE(opened.ok()) << opened.status();
  EXPECT_EQ((*opened)->config().learner.threads, 3);
}

TEST(RunTest, PauseResumeStopAndManualPhase) {
  RunConfig c = SmallConfig(1000000);
  c.log_interval_t_env = 200;
  auto run = Run::Create("p", c, TempDir("pause"), "qmix_cadp");
  ASSERT_TRUE(run.ok());
  EXPECT_EQ((*run)->Pause().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE((*run)->Start().ok());
  EXPECT_EQ((*run)->Start().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE((*run)->SetPhase(Phase::kPruning).ok());
  EXPECT_TRUE((*run)->status().phase_manual);
  ASSERT_TRUE((*run)->Pause().ok());
  RunStatus s = (*run)->status();
  EXPECT_EQ(s.state, RunState::kPaused);
  EXPECT_EQ(s.latest_checkpoint_t_env, s.t_env);  // pausing checkpoints
  {
    // The file says so by the time Pause returns (bench/crash_trials.py read RUNNING there).
    std::ifstream in(fs::path((*run)->run_dir()) / "status.json");
    std::stringstream text;
    text << in.rdbuf();
    EXPECT_EQ((*Json::Parse(text.str()))["state"].string(), "RUN_STATE_PAUSED") << text.str();
  }
  const int64_t paused_at = s.t_env;
  ASSERT_TRUE((*run)->Resume().ok());
  ASSERT_TRUE((*run)->SetPhase(Phase::kAdvising).ok());
  auto saved = (*run)->SaveCheckpoint();
  ASSERT_TRUE(saved.ok()) << saved.status();
  EXPECT_GE(*saved, paused_at);
  ASSERT_TRUE((*run)->Stop().ok());
  s = (*run)->status();
  EXPECT_EQ(s.state, RunState::kStopped);
  EXPECT_EQ(s.phase, Phase::kAdvising);  // the manual phase held against the schedule
  EXPECT_EQ((*run)->Resume().code(), absl::StatusCode::kFailedPrecondition);
  bool finished = false;
  auto events = (*run)->Events(0, absl::Seconds(1), &finished);
  EXPECT_TRUE(finished);
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.back().kind, RunEvent::Kind::kFinished);
}

// Admission: a run whose buffers would not fit the limit is refused before anything is allocated,
// and leaves no directory behind; the estimate's replay part is the buffer's exact size.
TEST(RunTest, MemoryLimitRefusesARunThatWouldNotFit) {
  RunConfig c = SmallConfig(1000);
  const std::string dir = TempDir("memory");
  auto refused = Run::Create("m", c, dir, "qmix_cadp", /*max_memory_bytes=*/1 << 20);
  ASSERT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted) << refused.status();
  EXPECT_NE(refused.status().message().find("replay buffer"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir));
  auto env = MakeEnvironment("combat/3m", EnvironmentOptions(), 1);
  ASSERT_TRUE(env.ok()) << env.status();
  const RunMemory m = EstimateRunMemory(c, (*env)->spec());
  // 3m: 3 agents, obs 30, state 48, 9 actions, 61 slots; floats, bytes and ints per episode.
  const int64_t per_episode =
      4 * (61 * 3 * 30 + 61 * 48 + 60) + (61 * 3 * 9 + 2 * 60) + 4 * (60 * 3 + 1) + 4;
  EXPECT_EQ(m.replay_bytes, c.learner.buffer_size * per_episode);
  EXPECT_GT(m.batch_bytes, 0);
  EXPECT_GT(m.parameter_bytes, 0);
  auto admitted = Run::Create("m", c, dir, "qmix_cadp", m.total());
  EXPECT_TRUE(admitted.ok()) << admitted.status();
}

// StopRun does not wait for a long evaluation: the test episodes stop between batches, and the
// cut evaluation is not reported. The first iteration plays one batch of episodes (t_env > 0) and
// then evaluates 100000 test episodes (minutes); while t_env stays where that batch left it, the
// worker is inside that evaluation, which is where Stop must find it.
TEST(RunTest, StopCutsALongEvaluationShort) {
  RunConfig c = SmallConfig(1000000);
  c.evaluation.test_episodes = 100000;
  auto run = Run::Create("long-eval", c, TempDir("long_eval"), "qmix_cadp");
  ASSERT_TRUE(run.ok()) << run.status();
  ASSERT_TRUE((*run)->Start().ok());
  ASSERT_TRUE(WaitUntil(absl::Minutes(2), [&] { return (*run)->status().t_env > 0; }))
      << "the first episodes never finished";
  const int64_t first_t_env = (*run)->status().t_env;
  absl::SleepFor(absl::Milliseconds(500));  // well inside the evaluation
  ASSERT_EQ((*run)->status().t_env, first_t_env) << "the evaluation ended before Stop";
  absl::Status stopped;
  const absl::Duration latency = ReturnsWithin(absl::Minutes(2), "Stop during an evaluation",
                                               [&] { stopped = (*run)->Stop(); });
  ASSERT_TRUE(stopped.ok()) << stopped;
  std::cout << "stop_latency_ms=" << absl::ToDoubleMilliseconds(latency) << "\n";
  // One test episode batch is milliseconds; the whole evaluation minutes.
  EXPECT_LT(latency, absl::Seconds(10));
  EXPECT_EQ((*run)->status().state, RunState::kStopped);
  EXPECT_EQ((*run)->status().t_env, first_t_env);
  bool finished = false;
  for (const RunEvent& e : (*run)->Events(0, absl::ZeroDuration(), &finished)) {
    EXPECT_NE(e.kind, RunEvent::Kind::kEvaluation) << e.data.Dump();
  }
  EXPECT_TRUE(finished);
}

// WatchRun from the start after a server restart: the event log is read back from events.jsonl
// (a line torn by a crash ends it), and new events continue the sequence.
TEST(RunTest, EventLogSurvivesReopening) {
  RunConfig c = SmallConfig(1000000);
  c.log_interval_t_env = 200;
  const std::string dir = TempDir("events");
  std::vector<RunEvent> before;
  {
    auto run = Run::Create("e", c, dir, "qmix_cadp");
    ASSERT_TRUE(run.ok()) << run.status();
    ASSERT_TRUE((*run)->Start().ok());
    ASSERT_TRUE(WaitUntil(absl::Minutes(2), [&] { return (*run)->NextEventSequence() >= 3; }))
        << "fewer than 3 events in 2 minutes";
    bool finished = false;
    ASSERT_TRUE((*run)->Stop().ok());
    before = (*run)->Events(0, absl::ZeroDuration(), &finished);
    EXPECT_TRUE(finished);
  }
  ASSERT_GE(before.size(), 4u);
  { std::ofstream(fs::path(dir) / "events.jsonl", std::ios::app) << "{\"sequence\": 99, \"t_"; }
  auto reopened = Run::Open("e", dir);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  bool finished = false;
  const std::vector<RunEvent> after = (*reopened)->Events(0, absl::ZeroDuration(), &finished);
  ASSERT_EQ(after.size(), before.size());
  for (size_t i = 0; i < after.size(); ++i) {
    EXPECT_EQ(after[i].sequence, static_cast<int64_t>(i));
    EXPECT_EQ(after[i].kind, before[i].kind) << i;
    EXPECT_EQ(after[i].t_env, before[i].t_env) << i;
    EXPECT_EQ(after[i].data.Dump(), before[i].data.Dump()) << i;
  }
  EXPECT_EQ(after.back().kind, RunEvent::Kind::kFinished);
  EXPECT_EQ((*reopened)->NextEventSequence(), static_cast<int64_t>(before.size()));
}

// The run's files as a reader after a crash finds them: every line of the logs parses, and
// status.json does.
void ExpectWholeFiles(const std::string& dir) {
  for (const char* log : {"metrics.jsonl", "events.jsonl"}) {
    std::ifstream in(fs::path(dir) / log);
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
      ++n;
      EXPECT_TRUE(Json::Parse(line).ok()) << log << " line " << n << ": " << line;
    }
  }
  std::ifstream status(fs::path(dir) / "status.json");
  std::stringstream text;
  text << status.rdbuf();
  EXPECT_TRUE(Json::Parse(text.str()).ok()) << "status.json: " << text.str();
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    EXPECT_NE(entry.path().extension(), ".tmp") << entry.path();
  }
}

// A full disk in the middle of training (found by bench/crash_trials.py's disk trials, where the
// run FAILED, a partial checkpoint.tmp held the space, and status.json was renamed over by an
// empty file): the run pauses with an error naming the write, its files stay whole, and once
// there is room again it resumes to its end with every metrics record on disk.
TEST(RunTest, AWriteTheDiskRefusesPausesTheRunAndNothingIsLost) {
  RunConfig c = SmallConfig(1600);
  const std::string dir = TempDir("full_disk");
  auto run = Run::Create("f", c, dir, "qmix_cadp");
  ASSERT_TRUE(run.ok()) << run.status();
  ASSERT_TRUE((*run)->Start().ok());
  ASSERT_TRUE(
      WaitUntil(absl::Minutes(2), [&] { return (*run)->status().latest_checkpoint_t_env > 0; }));
  const int64_t first = (*run)->status().latest_checkpoint_t_env;
  const std::string first_path =
      (fs::path(dir) / "checkpoints" / (std::to_string(first) + ".ckpt")).string();
  // Room for the small files, not for the next checkpoint.
  auto limit = std::make_unique<ScopedFileSizeLimit>(fs::file_size(first_path) / 2);
  ASSERT_TRUE((*run)->Wait(absl::Minutes(2))) << "the run did not stop on the full disk";
  RunStatus s = (*run)->status();
  EXPECT_EQ(s.state, RunState::kPaused) << s.error;
  EXPECT_NE(s.error.find("paused by a failed write"), std::string::npos) << s.error;
  EXPECT_NE(s.error.find("File too large"), std::string::npos) << s.error;
  EXPECT_EQ((*run)->SaveCheckpoint().status().code(), absl::StatusCode::kOutOfRange);  // EFBIG
  ExpectWholeFiles(dir);
  EXPECT_TRUE(nn::TensorArchive::ReadFile(first_path).ok());
  limit.reset();
  ASSERT_TRUE((*run)->Resume().ok());
  EXPECT_TRUE((*run)->status().error.empty());
  ASSERT_TRUE((*run)->Wait(absl::Minutes(5)));
  s = (*run)->status();
  EXPECT_EQ(s.state, RunState::kCompleted) << s.error;
  ExpectWholeFiles(dir);
  // The file holds every record the run logged, the one the disk refused included.
  std::ifstream in(fs::path(dir) / "metrics.jsonl");
  std::vector<double> on_disk, in_memory;
  for (std::string line; std::getline(in, line);) {
    on_disk.push_back((*Json::Parse(line))["t_env"].number());
  }
  for (const Json& r : (*run)->Metrics()) in_memory.push_back(r["t_env"].number());
  EXPECT_EQ(on_disk, in_memory);
}

// What a kill -9 can leave (bench/crash_trials.py): temporary files of writes cut short, which
// Open removes; and a damaged newest checkpoint, past which Open falls back to the one before.
TEST(RunTest, OpenRemovesTemporaryFilesAndFallsBackToAnIntactCheckpoint) {
  RunConfig c = SmallConfig(1000000);
  const std::string dir = TempDir("crashed");
  {
    auto run = Run::Create("k", c, dir, "qmix_cadp");
    ASSERT_TRUE(run.ok()) << run.status();
    ASSERT_TRUE((*run)->Start().ok());
    ASSERT_TRUE(WaitUntil(absl::Minutes(2), [&] { return (*run)->status().t_env > 900; }));
    ASSERT_TRUE((*run)->Pause().ok());  // checkpoints at 400+, 800+ and the pause
  }
  std::vector<int64_t> steps;
  for (const auto& e : fs::directory_iterator(fs::path(dir) / "checkpoints")) {
    steps.push_back(std::stoll(e.path().stem().string()));
  }
  std::sort(steps.begin(), steps.end());
  ASSERT_GE(steps.size(), 3u);
  const fs::path newest = fs::path(dir) / "checkpoints" / (std::to_string(steps.back()) + ".ckpt");
  {
    std::fstream f(newest, std::ios::in | std::ios::out | std::ios::binary);
    const auto middle = static_cast<std::streamoff>(fs::file_size(newest) / 2);
    f.seekg(middle);
    const char byte = static_cast<char>(f.get());
    f.seekp(middle);
    f.put(static_cast<char>(~byte));  // the checksum no longer matches
  }
  std::ofstream(fs::path(dir) / "checkpoints" / "999999.ckpt.tmp") << "CADPTNSR";
  std::ofstream(fs::path(dir) / "status.json.tmp") << "{\"run_id\"";
  auto reopened = Run::Open("k", dir);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  const RunStatus s = (*reopened)->status();
  EXPECT_EQ(s.state, RunState::kPaused);
  EXPECT_EQ(s.t_env, steps[steps.size() - 2]);
  for (const Json& r : (*reopened)->Metrics()) EXPECT_LE(r["t_env"].number(), s.t_env);
  ExpectWholeFiles(dir);
}

// A reader of a long event log (WatchRun from the start) takes it in slices.
TEST(RunTest, EventsComeInSlicesOfTheAskedSize) {
  auto run = Run::Create("s", SmallConfig(1000), TempDir("slices"), "qmix_cadp");
  ASSERT_TRUE(run.ok()) << run.status();
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE((*run)->SetPhase(i % 2 ? Phase::kAdvising : Phase::kPruning).ok());
  }
  bool finished = true;
  std::vector<RunEvent> slice = (*run)->Events(0, absl::ZeroDuration(), &finished, 2);
  ASSERT_EQ(slice.size(), 2u);
  EXPECT_EQ(slice[1].sequence, 1);
  EXPECT_FALSE(finished);
  slice = (*run)->Events(4, absl::ZeroDuration(), &finished, 2);
  ASSERT_EQ(slice.size(), 1u);
  EXPECT_EQ(slice[0].sequence, 4);
  EXPECT_EQ((*run)->Events(0, absl::ZeroDuration(), &finished).size(), 5u);
}

TEST(RunTest, EvaluateBothModesAndRejectsCentralizedForRnn) {
  auto run = Run::Create("e", SmallConfig(500), TempDir("eval"), "qmix_cadp");
  ASSERT_TRUE(run.ok());
  auto results = (*run)->Evaluate({}, 2, /*record=*/true);
  ASSERT_TRUE(results.ok()) << results.status();
  ASSERT_EQ(results->size(), 2u);
  for (const EvaluationResult& r : *results) {
    EXPECT_EQ(r.episodes, 2);
    ASSERT_EQ(r.traces.size(), 2u);
    const EpisodeTrace& t = r.traces[0];
    const size_t steps = t.actions.size() / 3;
    EXPECT_EQ(t.frames.size(), steps + 1);
    EXPECT_EQ(t.confidence.size(), steps * 2 * 3 * 3);
  }
  RunConfig rnn = SmallConfig(500);
  rnn.agent.kind = AgentKind::kRnn;
  auto plain = Run::Create("q", rnn, TempDir("rnn"), "qmix");
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ((*plain)->Evaluate({ExecutionMode::kCentralized}, 1, false).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*plain)->SetPhase(Phase::kPruning).code(), absl::StatusCode::kFailedPrecondition);
}

TEST(RunTest, BadConfigIsRejected) {
  RunConfig c = SmallConfig(100);
  c.scenario = "combat/nope";
  EXPECT_EQ(Run::Create("x", c, TempDir("bad"), "").status().code(), absl::StatusCode::kNotFound);
  c.scenario = "combat/3m";
  c.learner.batch_size = 0;
  EXPECT_EQ(Run::Create("x", c, TempDir("bad2"), "").status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace cadp

namespace cadp {
namespace {

// Issue 10's campaign resume: an evaluation logged with a later record (test_interval and
// log_interval_t_env differ, as in every preset) survives a checkpoint written in between, so the
// continued run's records equal the uninterrupted run's in every key but the wall-clock rates.
TEST(RunTest, RestoreKeepsAnEvaluationNotYetLogged) {
  RunConfig c = SmallConfig(1600);
  c.checkpoint.include_replay = true;
  c.evaluation.test_interval = 300;
  c.log_interval_t_env = 250;
  c.checkpoint.interval_t_env = 100;
  const std::string dir_a = TempDir("pending_a"), dir_b = TempDir("pending_b");
  auto a = Run::Create("a", c, dir_a, "qmix_cadp");
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE((*a)->Start().ok());
  ASSERT_TRUE((*a)->Wait(absl::Minutes(5)));
  ASSERT_EQ((*a)->status().state, RunState::kCompleted) << (*a)->status().error;
  // The first checkpoint that lies between an evaluation and the record that carries it, with no
  // other evaluation in between to replace it (found from the run's event log, so the test does
  // not depend on episode lengths).
  bool finished = false;
  const std::vector<RunEvent> events = (*a)->Events(0, absl::Seconds(1), &finished);
  int64_t restore_t = 0;
  bool pending = false;  // an evaluation not yet logged
  for (size_t i = 0; i < events.size() && restore_t == 0; ++i) {
    const RunEvent& e = events[i];
    if (e.kind == RunEvent::Kind::kEvaluation) pending = true;
    if (e.kind == RunEvent::Kind::kProgress) pending = false;
    if (e.kind != RunEvent::Kind::kCheckpoint || !pending || e.t_env >= c.t_max) continue;
    for (size_t j = i + 1; j < events.size(); ++j) {
      if (events[j].kind == RunEvent::Kind::kEvaluation) break;
      if (events[j].kind == RunEvent::Kind::kProgress) {
        restore_t = e.t_env;
        break;
      }
    }
  }
  ASSERT_GT(restore_t, 0) << "no checkpoint fell between an evaluation and its record";
  fs::copy(dir_a, dir_b, fs::copy_options::recursive);
  auto b = Run::Open("b", dir_b);
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_TRUE((*b)->Restore(restore_t).ok());
  ASSERT_TRUE((*b)->Resume().ok());
  ASSERT_TRUE((*b)->Wait(absl::Minutes(5)));
  ASSERT_EQ((*b)->status().state, RunState::kCompleted);
  const std::vector<Json> ma = (*a)->Metrics(restore_t + 1), mb = (*b)->Metrics(restore_t + 1);
  ASSERT_EQ(ma.size(), mb.size());
  ASSERT_FALSE(ma.empty());
  EXPECT_FALSE(ma[0]["test_c_battle_won_mean"].is_null());  // the pending evaluation's record
  for (size_t i = 0; i < ma.size(); ++i) {
    Json ra = ma[i], rb = mb[i];
    for (const char* wall_clock : {"env_steps_per_s", "learner_steps_per_s"}) {
      ra.Set(wall_clock, 0.0);
      rb.Set(wall_clock, 0.0);
    }
    EXPECT_EQ(ra.Dump(), rb.Dump()) << "record " << i;
  }
}

}  // namespace
}  // namespace cadp
