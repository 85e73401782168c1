// bench_training_throughput: how fast does one training run go, and how close is its learner to
// the machine's GEMM speed?
//
// Three configurations of a real Run (the qmix_cadp preset on the scenario; no evaluations while
// measured), each warmed up until its replay buffer holds a batch of real episodes and it has
// taken learner steps, then measured in turns (round-robin windows, the others paused) so that
// the shared machine's load falls on all of them alike:
//   baseline  the old configuration: Eigen GEMM (OverrideGemmBackend), learner.threads = 1;
//   default   this build's GEMM backend and learner.threads resolved as CreateRun does (the
//             learner thread cap: the machine's hardware threads);
//   two_runs  two runs of one learner thread each, side by side (the campaign's alternative to
//             one two-thread run); their env steps/s summed;
//   mappo_cadp the mappo_cadp preset on the scenario (on-policy rollouts of 8 x 400 steps and
//             their PPO epochs; issue 13), its learner threads as CreateRun resolves them.
// Env steps/s counts from the first to the last episode end seen in each window; for mappo_cadp,
// whose iterations are a whole rollout and its update (seconds each), from the resume to the end
// of the iteration the pause waits for.
//
// Between the windows, in the same turns: a learner step of the default configuration on a batch
// of real episodes (played by an EpisodeRunner with epsilon 1, as a fresh run's are), timed
// (learner_ms: the fastest of the turns' steps, the median printed beside), and each of that step's
// own products (M, N, K, transpositions; recorded with SetGemmShapeLog) timed warm and alone on the
// same T threads with the chosen backend: T copies at once, one per thread, as the step's shards
// run them. The floor is the sum over the products of flops_i / rate_i; gemm_thread_scaling is that
// aggregate rate on T threads over one thread.
//
// Usage: bench_training_throughput [scenario=combat/5m_vs_6m] [seconds=S (default 60)]
//        [rounds=R (default 4)]
// Last line: scenario=X env_steps_per_s=A baseline_env_steps_per_s=B ratio=A/B
// two_runs_env_steps_per_s=E mappo_cadp_env_steps_per_s=M mappo_ratio=M/A learner_ms=C
// learner_floor_ms=D floor_ratio=D/C gemm_thread_scaling=G threads=T
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "core/envs/registry.h"
#include "core/learners/q_learner.h"
#include "core/nn/gemm.h"
#include "core/rollout/episode_runner.h"
#include "core/runtime/presets.h"
#include "core/rollout/replay_buffer.h"
#include "core/runtime/run.h"
#include "core/util/parallel.h"

namespace cadp {
namespace {

namespace fs = std::filesystem;
using nn::GemmShape;

double NowS() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void Check(const absl::Status& st, const char* what) {
  if (!st.ok()) {
    std::fprintf(stderr, "bench_training_throughput: %s: %s\n", what, st.ToString().c_str());
    std::exit(1);
  }
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// One configuration: its runs and what its windows measured.
struct Config {
  std::string name;
  std::vector<std::unique_ptr<Run>> runs;
  bool eigen = false;  // the GEMM override while it runs
  bool whole_iterations = false;  // measured from the resume to the end of the last iteration
  double steps = 0, seconds = 0;
};

// Resumes the configuration's runs for `window` seconds and adds up env steps from the first to
// the last episode end each run shows in that time.
void Measure(Config& c, double window) {
  if (c.whole_iterations) {
    const int64_t t0 = c.runs[0]->status().t_env;
    const double s0 = NowS();
    Check(c.runs[0]->Resume(), "Resume");
    std::this_thread::sleep_for(std::chrono::duration<double>(window));
    Check(c.runs[0]->Pause(), "Pause");
    c.runs[0]->Wait();  // the pause takes effect after the running iteration
    c.steps += static_cast<double>(c.runs[0]->status().t_env - t0);
    c.seconds += NowS() - s0;
    return;
  }
  nn::OverrideGemmBackend(c.eigen ? std::optional(nn::GemmBackend::kEigen) : std::nullopt);
  for (auto& r : c.runs) Check(r->Resume(), "Resume");
  struct Seen {  // episode ends seen in this window
    int64_t prev = 0, first_t = -1, last_t = -1;
    double first_s = 0, last_s = 0;
  };
  std::vector<Seen> seen(c.runs.size());
  for (size_t i = 0; i < seen.size(); ++i) seen[i].prev = c.runs[i]->status().t_env;
  const double end = NowS() + window;
  while (NowS() < end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    for (size_t i = 0; i < seen.size(); ++i) {
      Seen& w = seen[i];
      const int64_t t = c.runs[i]->status().t_env;
      if (t == w.prev) continue;
      const double now = NowS();
      if (w.first_t < 0) {
        w.first_t = t;
        w.first_s = now;
      }
      w.last_t = t;
      w.last_s = now;
      w.prev = t;
    }
  }
  for (auto& r : c.runs) Check(r->Pause(), "Pause");
  for (auto& r : c.runs) r->Wait();
  nn::OverrideGemmBackend(std::nullopt);
  // Side by side runs: their rates add; the window is the mean of their spans.
  double rate = 0, span = 0;
  for (const Seen& w : seen) {
    if (w.first_t < 0 || w.last_s <= w.first_s) continue;
    rate += static_cast<double>(w.last_t - w.first_t) / (w.last_s - w.first_s);
    span += (w.last_s - w.first_s) / static_cast<double>(seen.size());
  }
  c.steps += rate * span;
  c.seconds += span;
}

std::unique_ptr<Run> MakeRun(const RunConfig& config, const std::string& dir,
                             const std::string& id, const std::string& preset = "qmix_cadp") {
  auto run = Run::Create(id, config, (fs::path(dir) / id).string(), preset);
  Check(run.status(), "Run::Create");
  Check((*run)->Start(), "Start");
  // Warm-up: a replay buffer holding a batch of real episodes, and a few learner steps taken.
  while ((*run)->status().train_steps < 3) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if ((*run)->status().state == RunState::kFailed) {
      std::fprintf(stderr, "run failed: %s\n", (*run)->status().error.c_str());
      std::exit(1);
    }
  }
  Check((*run)->Pause(), "Pause");
  (*run)->Wait();
  return *std::move(run);
}

// Seconds per product of `s` with `threads` threads each computing one copy at once (warm).
double TimeShape(const GemmShape& s, int threads, std::vector<std::vector<float>>& scratch) {
  const nn::Index ar = s.trans_a ? s.k : s.m, ac = s.trans_a ? s.m : s.k;
  const nn::Index br = s.trans_b ? s.n : s.k, bc = s.trans_b ? s.k : s.n;
  scratch.resize(3 * static_cast<size_t>(threads));
  for (int t = 0; t < threads; ++t) {
    scratch[3 * t].assign(ar * ac, 0.5f);
    scratch[3 * t + 1].assign(br * bc, 0.25f);
    scratch[3 * t + 2].assign(s.m * s.n, 0.f);
  }
  const int reps = std::max(3, static_cast<int>(1e-3 * 100e9 / std::max(1.0, s.flops())));
  auto run = [&](int t, int count) {
    for (int r = 0; r < count; ++r) {
      nn::Gemm<float>(s.trans_a, s.trans_b, s.m, s.n, s.k, scratch[3 * t].data(), ac,
                      scratch[3 * t + 1].data(), bc, 1.f, scratch[3 * t + 2].data(), s.n);
    }
  };
  ParallelShards(threads, [&](int t) { run(t, 1); });  // warm
  const double t0 = NowS();
  ParallelShards(threads, [&](int t) { run(t, reps); });
  return (NowS() - t0) / reps;
}

int Main(int argc, char** argv) {
  std::string scenario = "combat/5m_vs_6m";
  double seconds = 60;
  int rounds = 4;
  for (int k = 1; k < argc; ++k) {
    const char* eq = std::strchr(argv[k], '=');
    if (eq == nullptr) continue;
    const std::string key(argv[k], eq - argv[k]);
    if (key == "scenario") scenario = eq + 1;
    if (key == "seconds") seconds = std::max(3.0, std::atof(eq + 1));
    if (key == "rounds") rounds = std::max(1, std::atoi(eq + 1));
  }
  auto preset = PresetConfig("qmix_cadp", scenario);
  Check(preset.status(), "PresetConfig");
  RunConfig base = *preset;
  base.t_max = int64_t{1} << 40;
  base.evaluation.test_interval = int64_t{1} << 40;  // training alone is measured
  base.checkpoint.interval_t_env = 0;
  base.checkpoint.keep = 1;
  base.learner.buffer_size = std::min(base.learner.buffer_size, 1000);
  const int threads = std::min(LearnerThreadCap(), base.learner.batch_size);  // CreateRun's

  const std::string dir =
      (fs::temp_directory_path() / ("bench_training_throughput_" + std::to_string(::getpid())))
          .string();
  fs::create_directories(dir);
  std::vector<Config> configs(4);
  {
    RunConfig c = base;
    c.learner.threads = 1;
    configs[0].name = "baseline (eigen, 1 thread)";
    configs[0].eigen = true;
    nn::OverrideGemmBackend(nn::GemmBackend::kEigen);
    configs[0].runs.push_back(MakeRun(c, dir, "baseline"));
    nn::OverrideGemmBackend(std::nullopt);
  }
  {
    RunConfig c = base;
    c.learner.threads = 0;  // resolved by Run::Create
    configs[1].name = "default (" + std::string(nn::GemmConfiguration()) + ", " +
                      std::to_string(threads) + " threads)";
    configs[1].runs.push_back(MakeRun(c, dir, "default"));
  }
  {
    RunConfig c = base;
    c.learner.threads = 1;
    configs[2].name = "two runs of 1 thread";
    configs[2].runs.push_back(MakeRun(c, dir, "side_a"));
    c.seed = base.seed + 1;
    configs[2].runs.push_back(MakeRun(c, dir, "side_b"));
  }
  {
    auto mappo = PresetConfig("mappo_cadp", scenario);
    Check(mappo.status(), "PresetConfig");
    RunConfig c = *mappo;
    c.t_max = base.t_max;
    c.evaluation.test_interval = base.evaluation.test_interval;
    c.checkpoint = base.checkpoint;
    c.learner.threads = 0;
    configs[3].name = "mappo_cadp";
    configs[3].whole_iterations = true;
    configs[3].runs.push_back(MakeRun(c, dir, "mappo_cadp", "mappo_cadp"));
  }

  // The learner-step probe: the default configuration's learner on real episodes.
  auto env_list = std::vector<std::unique_ptr<Environment>>();
  {
    auto env = MakeEnvironment(scenario, EnvironmentOptions(base.env_options), base.seed + 7);
    Check(env.status(), "MakeEnvironment");
    env_list.push_back(*std::move(env));
  }
  EpisodeRunner runner(std::move(env_list));
  const EnvironmentSpec spec = runner.spec();
  LearnerConfig lc = base.learner;
  lc.threads = threads;
  auto learner = QLearner::Create(base.agent, base.mixer, lc, base.pruning, spec, base.seed);
  Check(learner.status(), "QLearner::Create");
  ReplayBuffer buffer(4 * lc.batch_size, spec);
  {
    Rng rng(base.seed + 9);
    std::vector<EpisodeBatch> records = {ReplayBuffer::NewEpisode(spec)};
    auto policy = (*learner)->Snapshot();
    for (int e = 0; e < 2 * lc.batch_size; ++e) {
      auto done = runner.Run(*policy, ExecutionMode::kCentralized, 1.0, rng, &records);
      Check(done.status(), "EpisodeRunner::Run");
      buffer.Insert(records[0], (*done)[0].length);
    }
  }
  Rng sample_rng(base.seed + 11);
  EpisodeBatch batch;
  buffer.Sample(lc.batch_size, sample_rng, &batch);
  for (int k = 0; k < 2; ++k) (*learner)->Train(batch, base.pruning.alpha);  // warm
  std::vector<GemmShape> log;
  nn::SetGemmShapeLog(&log);
  (*learner)->Train(batch, base.pruning.alpha);
  nn::SetGemmShapeLog(nullptr);
  std::vector<std::pair<GemmShape, int>> shapes;
  for (const GemmShape& s : log) {
    auto it = std::find_if(shapes.begin(), shapes.end(), [&](auto& p) { return p.first == s; });
    if (it == shapes.end()) {
      shapes.push_back({s, 1});
    } else {
      ++it->second;
    }
  }
  double flops = 0;
  for (const auto& [s, count] : shapes) flops += count * s.flops();
  std::vector<std::vector<float>> scratch;
  std::vector<double> best_t(shapes.size(), 1e30), best_1(shapes.size(), 1e30);
  std::vector<double> learner_ms;

  const double window = seconds / (rounds * static_cast<double>(configs.size()));
  std::printf(
      "scenario=%s: %d rounds of %.1f s per configuration; learner step: batch %d x %d "
      "steps, %zu products (%.2f GFLOP), T=%d\n",
      scenario.c_str(), rounds, window, batch.batch_size, batch.max_t, log.size(), flops * 1e-9,
      threads);
  std::fflush(stdout);
  for (int round = 0; round < rounds; ++round) {
    for (size_t c = 0; c < configs.size(); ++c) {
      Measure(configs[(c + round) % configs.size()], window);
    }
    for (int k = 0; k < 5; ++k) {
      const double t0 = NowS();
      (*learner)->Train(batch, base.pruning.alpha);
      learner_ms.push_back((NowS() - t0) * 1e3);
    }
    for (size_t i = 0; i < shapes.size(); ++i) {
      best_t[i] = std::min(best_t[i], TimeShape(shapes[i].first, threads, scratch));
      best_1[i] = std::min(best_1[i], TimeShape(shapes[i].first, 1, scratch));
    }
  }
  // Products that ran T at a time take t_T / T each; on one thread t_1.
  double floor_ms = 0, floor_1_ms = 0;
  for (size_t i = 0; i < shapes.size(); ++i) {
    floor_ms += shapes[i].second * best_t[i] / threads * 1e3;
    floor_1_ms += shapes[i].second * best_1[i] * 1e3;
  }
  for (const Config& c : configs) {
    std::printf("%-32s env_steps_per_s=%.1f over %.1f s\n", c.name.c_str(),
                c.seconds > 0 ? c.steps / c.seconds : 0.0, c.seconds);
  }
  const double a = configs[1].seconds > 0 ? configs[1].steps / configs[1].seconds : 0;
  const double b = configs[0].seconds > 0 ? configs[0].steps / configs[0].seconds : 0;
  const double e = configs[2].seconds > 0 ? configs[2].steps / configs[2].seconds : 0;
  const double mp = configs[3].seconds > 0 ? configs[3].steps / configs[3].seconds : 0;
  // The fastest step, as the floor's rates are the fastest timings: on a machine shared with
  // other jobs both are then the least disturbed figures (the median is printed beside).
  const double lms = *std::min_element(learner_ms.begin(), learner_ms.end());
  std::printf(
      "learner step: fastest %.2f ms, median %.2f ms over %zu steps; its GEMM floor %.2f "
      "ms on %d threads (%.1f GFLOP/s), %.2f ms on one (%.1f GFLOP/s)\n",
      lms, Median(learner_ms), learner_ms.size(), floor_ms, threads, flops / floor_ms * 1e-6,
      floor_1_ms, flops / floor_1_ms * 1e-6);
  std::printf(
      "scenario=%s env_steps_per_s=%.1f baseline_env_steps_per_s=%.1f ratio=%.2f "
      "two_runs_env_steps_per_s=%.1f mappo_cadp_env_steps_per_s=%.1f mappo_ratio=%.2f "
      "learner_ms=%.2f learner_floor_ms=%.2f floor_ratio=%.2f gemm_thread_scaling=%.2f "
      "threads=%d\n",
      scenario.c_str(), a, b, b > 0 ? a / b : 0.0, e, mp, a > 0 ? mp / a : 0.0, lms, floor_ms,
      floor_ms / lms, floor_1_ms / floor_ms, threads);
  configs.clear();  // closes the runs before their directory goes
  std::error_code ec;
  fs::remove_all(dir, ec);
  return 0;
}

}  // namespace
}  // namespace cadp

int main(int argc, char** argv) { return cadp::Main(argc, argv); }
