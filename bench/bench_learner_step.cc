// bench_learner_step: one Q-learner step at 5m_vs_6m sizes (5 agents, 12 actions, obs 55, state
// 98; CADP agent with the head advice path, QMIX mixer; batch 32 episodes of 70 transitions, i.e.
// 71 slots): online and target forwards, double-Q targets, TD + pruning loss, backward, gradient
// clip, Adam. float32, single-threaded Eigen, as a Run's worker thread runs it.
//
// Then runs the same step in plain PyTorch (bench/bench_learner_step_torch.py: nn.Linear and
// nn.GRUCell modules, PyMARL's per-time-step loop, torch.optim.Adam, torch.set_num_threads(1),
// Debian's /usr/bin/python3) and prints the ratio.
//
// Usage: bench_learner_step [repeats (default 10)] [--no-torch] [agents=N actions=A obs=O
//        state=S max_t=T batch=B threads=K] (other sizes than 5m_vs_6m, and threads, skip the
//        PyTorch side; with threads > 1 compare the wall-clock figures, the thread CPU time is
//        the calling thread's alone)
// Each side reports the median of its steps after warm-up in wall-clock and in thread CPU time;
// the summary compares CPU times (this thread's for C++, the Python process's for PyTorch; both
// single-threaded), which stay comparable when other processes share the machine. The last line is
// `cpp_ms=X torch_ms=Y ratio=Z` (torch_ms=nan with --no-torch).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "core/learners/q_learner.h"

#ifndef CADP_BENCH_TORCH_SCRIPT
#define CADP_BENCH_TORCH_SCRIPT "bench/bench_learner_step_torch.py"
#endif

namespace cadp {
namespace {

// Sizes (5m_vs_6m by default; key=value arguments change them, e.g. for combat/3m:
// agents=3 actions=9 obs=30 state=48 max_t=60).
int kAgents = 5, kActions = 12, kObs = 55, kState = 98, kBatch = 32, kMaxT = 70, kThreads = 1;

double NowMs() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

EpisodeBatch RandomBatch(uint64_t seed) {
  Rng rng(seed);
  EpisodeBatch b;
  b.batch_size = kBatch;
  b.max_t = kMaxT;
  b.n_agents = kAgents;
  b.obs_size = kObs;
  b.state_size = kState;
  b.n_actions = kActions;
  b.Resize();
  for (auto& v : b.obs) v = static_cast<float>(rng.Uniform(-1, 1));
  for (auto& v : b.state) v = static_cast<float>(rng.Uniform(-1, 1));
  for (auto& v : b.avail_actions) v = rng.Uniform() < 0.8 ? 1 : 0;
  for (size_t k = 0; k < b.avail_actions.size(); k += kActions) b.avail_actions[k] = 1;
  for (auto& a : b.actions) a = 0;
  for (auto& r : b.reward) r = static_cast<float>(rng.Uniform(0, 1));
  std::fill(b.filled.begin(), b.filled.end(), 1);
  std::fill(b.terminated.begin(), b.terminated.end(), 0);
  for (int e = 0; e < kBatch; ++e) b.terminated[static_cast<size_t>(e) * kMaxT + kMaxT - 1] = 1;
  return b;
}

double ThreadCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

int Main(int argc, char** argv) {
  int repeats = 10;
  bool torch = true;
  for (int k = 1; k < argc; ++k) {
    const char* eq = std::strchr(argv[k], '=');
    if (std::strcmp(argv[k], "--no-torch") == 0) {
      torch = false;
    } else if (eq != nullptr) {
      const std::string key(argv[k], eq - argv[k]);
      const int value = std::atoi(eq + 1);
      if (key == "agents") kAgents = value;
      if (key == "actions") kActions = value;
      if (key == "obs") kObs = value;
      if (key == "state") kState = value;
      if (key == "max_t") kMaxT = value;
      if (key == "batch") kBatch = value;
      if (key == "threads") kThreads = value;
      torch = false;  // the PyTorch side runs the 5m_vs_6m sizes only
    } else {
      repeats = std::max(1, std::atoi(argv[k]));
    }
  }
  EnvironmentSpec spec;
  spec.n_agents = kAgents;
  spec.n_actions = kActions;
  spec.obs_size = kObs;
  spec.state_size = kState;
  spec.unit_dim = 1;
  spec.episode_limit = kMaxT;
  AgentConfig agent;  // CADP, head path, hidden 64, 4 heads x 32
  MixerConfig mixer;  // QMIX, embed 32
  LearnerConfig learner;
  learner.threads = kThreads;
  PruningConfig pruning;
  auto l = QLearner::Create(agent, mixer, learner, pruning, spec, 1);
  if (!l.ok()) {
    std::fprintf(stderr, "%s\n", l.status().ToString().c_str());
    return 1;
  }
  const EpisodeBatch batch = RandomBatch(7);
  for (int k = 0; k < 2; ++k) (*l)->Train(batch, 0.5);
  std::vector<double> times, cpu;
  LearnerStats stats;
  for (int k = 0; k < repeats; ++k) {
    const double start = NowMs(), cpu_start = ThreadCpuMs();
    stats = (*l)->Train(batch, 0.5);
    times.push_back(NowMs() - start);
    cpu.push_back(ThreadCpuMs() - cpu_start);
  }
  const double cpp_ms = Median(cpu);
  std::printf(
      "cpp: wall median %.2f ms (min %.2f), thread CPU median %.2f ms over %d steps "
      "(loss %.4f, td %.4f, pruning %.4f)\n",
      Median(times), *std::min_element(times.begin(), times.end()), cpp_ms, repeats, stats.loss,
      stats.td_loss, stats.pruning_loss);
  double torch_ms = std::nan("");
  if (torch) {
    const std::string cmd = std::string("/usr/bin/python3 ") + CADP_BENCH_TORCH_SCRIPT;
    std::fflush(stdout);
    FILE* pipe = popen(cmd.c_str(), "r");
    if (pipe != nullptr) {
      char line[512];
      while (std::fgets(line, sizeof(line), pipe) != nullptr) {
        std::fputs(line, stdout);
        const char* p = std::strstr(line, "torch_ms=");
        if (p != nullptr) torch_ms = std::atof(p + 9);
      }
      if (pclose(pipe) != 0)
        std::fprintf(stderr, "the PyTorch benchmark failed: %s\n", cmd.c_str());
    }
  }
  std::printf("cpp_ms=%.2f torch_ms=%.2f ratio=%.2f\n", cpp_ms, torch_ms, torch_ms / cpp_ms);
  return 0;
}

}  // namespace
}  // namespace cadp

int main(int argc, char** argv) { return cadp::Main(argc, argv); }
