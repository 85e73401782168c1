// bench_gemm_backends: which library should multiply the learner's matrices? Records every
// float32 product of one real Q-learner step (the qmix_cadp agent and mixer: online unroll, target
// unroll, backward) and of one decentralized acting step of E environments, at a scenario's sizes,
// then times each distinct product shape (M, N, K, transpositions) on every GEMM backend compiled
// into this build, one thread, warm, the backends interleaved round by round so that the shared
// machine's load falls on all of them alike.
//
// Usage: bench_gemm_backends [scenario=combat/5m_vs_6m] [rounds=7] [envs=8]
// Per shape: its count in the step, its share of the step's GEMM flops, and each backend's best
// GFLOP/s over the rounds; per product class (the transpositions x tall / per-step / acting rows),
// the time the step's products of that class would take on each backend. Last line:
// `scenario=X step_gemm_ms_eigen=A step_gemm_ms_openblas=B step_gemm_ms_onednn=C
// best_per_class_ms=D chosen_ms=E` (the chosen backend is this build's CADP_GEMM choice).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "core/agents/policy.h"
#include "core/envs/registry.h"
#include "core/learners/q_learner.h"
#include "core/nn/gemm.h"
#include "core/util/rng.h"

namespace cadp {
namespace {

using nn::GemmBackend;
using nn::GemmShape;

double NowS() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

EpisodeBatch RandomBatch(const EnvironmentSpec& spec, int batch, int max_t, uint64_t seed) {
  Rng rng(seed);
  EpisodeBatch b;
  b.batch_size = batch;
  b.max_t = max_t;
  b.n_agents = spec.n_agents;
  b.obs_size = spec.obs_size;
  b.state_size = spec.state_size;
  b.n_actions = spec.n_actions;
  b.Resize();
  for (auto& v : b.obs) v = static_cast<float>(rng.Uniform(-1, 1));
  for (auto& v : b.state) v = static_cast<float>(rng.Uniform(-1, 1));
  for (auto& v : b.avail_actions) v = rng.Uniform() < 0.8 ? 1 : 0;
  for (size_t k = 0; k < b.avail_actions.size(); k += spec.n_actions) b.avail_actions[k] = 1;
  for (auto& a : b.actions) a = 0;
  for (auto& r : b.reward) r = static_cast<float>(rng.Uniform(0, 1));
  std::fill(b.filled.begin(), b.filled.end(), 1);
  std::fill(b.terminated.begin(), b.terminated.end(), 0);
  for (int e = 0; e < batch; ++e) b.terminated[static_cast<size_t>(e) * max_t + max_t - 1] = 1;
  return b;
}

// The product class a shape belongs to: its transpositions and its rows, those of a whole
// unroll (products over all T*B*N rows, in 2048-row blocks, or reduced over them), of one GRU
// step (B*N rows), or of one acting step (E*N rows); vector products (a dimension of 1) apart.
std::string ClassOf(const GemmShape& s, int step_rows, int acting_rows) {
  const std::string t = std::string(s.trans_a ? "T" : "N") + (s.trans_b ? "T" : "N");
  if (s.m == 1 || s.n == 1 || s.k == 1) return t + "/vector";
  const nn::Index rows = s.trans_a ? s.k : s.m;  // the operands' long dimension
  if (rows <= acting_rows) return t + "/acting";
  if (rows <= step_rows) return t + "/step";
  return t + (s.trans_a ? "/reduce-unroll" : "/unroll");
}

int Main(int argc, char** argv) {
  std::string scenario = "combat/5m_vs_6m";
  int rounds = 7, envs = 8;
  for (int k = 1; k < argc; ++k) {
    const char* eq = std::strchr(argv[k], '=');
    if (eq == nullptr) continue;
    const std::string key(argv[k], eq - argv[k]);
    if (key == "scenario") scenario = eq + 1;
    if (key == "rounds") rounds = std::max(1, std::atoi(eq + 1));
    if (key == "envs") envs = std::max(1, std::atoi(eq + 1));
  }
  auto env = MakeEnvironment(scenario, {}, 1);
  if (!env.ok()) {
    std::fprintf(stderr, "%s\n", env.status().ToString().c_str());
    return 1;
  }
  const EnvironmentSpec spec = (*env)->spec();
  AgentConfig agent;  // the qmix_cadp preset's agent: CADP, head path, hidden 64, 4 heads x 32
  MixerConfig mixer;  // QMIX (the default)
  LearnerConfig learner;
  PruningConfig pruning;
  auto l = QLearner::Create(agent, mixer, learner, pruning, spec, 1);
  if (!l.ok()) {
    std::fprintf(stderr, "%s\n", l.status().ToString().c_str());
    return 1;
  }
  const int max_t = spec.episode_limit;
  const EpisodeBatch batch = RandomBatch(spec, learner.batch_size, max_t, 7);
  (*l)->Train(batch, 0.5);
  std::vector<GemmShape> log;
  nn::SetGemmShapeLog(&log);
  (*l)->Train(batch, 0.5);
  const size_t learner_products = log.size();
  {
    auto policy = (*l)->Snapshot();
    const size_t rows = static_cast<size_t>(envs) * spec.n_agents;
    std::vector<float> obs(rows * spec.obs_size, 0.1f), hidden(rows * policy->hidden_size(), 0.f),
        q(rows * spec.n_actions);
    std::vector<int32_t> last(rows, -1);
    const auto st = policy->Step(ExecutionMode::kDecentralized, obs, last, hidden,
                                 absl::MakeSpan(hidden), absl::MakeSpan(q), {});
    if (!st.ok()) std::fprintf(stderr, "acting: %s\n", st.ToString().c_str());
  }
  nn::SetGemmShapeLog(nullptr);
  std::printf("scenario=%s: %zu products in one learner step, %zu in one acting step of %d envs\n",
              scenario.c_str(), learner_products, log.size() - learner_products, envs);

  // Distinct shapes with their counts.
  std::vector<std::pair<GemmShape, int>> shapes;
  for (const GemmShape& s : log) {
    auto it = std::find_if(shapes.begin(), shapes.end(), [&](auto& p) { return p.first == s; });
    if (it == shapes.end()) {
      shapes.push_back({s, 1});
    } else {
      ++it->second;
    }
  }
  const std::vector<GemmBackend> backends = nn::AvailableGemmBackends();
  const size_t nb = backends.size();
  // best[shape][backend] seconds per product.
  std::vector<std::vector<double>> best(shapes.size(), std::vector<double>(nb, 1e30));
  Rng rng(3);
  for (int round = 0; round < rounds; ++round) {
    for (size_t si = 0; si < shapes.size(); ++si) {
      const GemmShape& s = shapes[si].first;
      const nn::Index ar = s.trans_a ? s.k : s.m, ac = s.trans_a ? s.m : s.k;
      const nn::Index br = s.trans_b ? s.n : s.k, bc = s.trans_b ? s.k : s.n;
      std::vector<float> a(ar * ac), b(br * bc), c(s.m * s.n);
      for (auto& v : a) v = static_cast<float>(rng.Uniform(-1, 1));
      for (auto& v : b) v = static_cast<float>(rng.Uniform(-1, 1));
      // Enough repetitions for ~2 ms per timing, at least 2.
      const int reps = std::max(2, static_cast<int>(2e-3 * 20e9 / std::max(1.0, s.flops())));
      for (size_t bi = 0; bi < nb; ++bi) {
        const size_t bk = (bi + round) % nb;  // rotate the order each round
        nn::GemmWith(backends[bk], s.trans_a, s.trans_b, s.m, s.n, s.k, a.data(), ac, b.data(), bc,
                     0.f, c.data(), s.n);  // warm
        const double t0 = NowS();
        for (int r = 0; r < reps; ++r) {
          nn::GemmWith(backends[bk], s.trans_a, s.trans_b, s.m, s.n, s.k, a.data(), ac, b.data(),
                       bc, 1.f, c.data(), s.n);
        }
        best[si][bk] = std::min(best[si][bk], (NowS() - t0) / reps);
      }
    }
  }
  double total_flops = 0;
  for (const auto& [s, count] : shapes) total_flops += count * s.flops();
  std::printf("%-4s %6s %6s %6s %5s %6s", "op", "M", "N", "K", "count", "flops%");
  for (GemmBackend b : backends) std::printf(" %9s", std::string(nn::GemmBackendName(b)).c_str());
  std::printf("  (GFLOP/s, best of %d rounds)  class\n", rounds);
  const int acting_rows = envs * spec.n_agents;
  std::map<std::string, std::vector<double>> class_ms;
  std::vector<double> total_ms(nb, 0.0);
  double chosen_ms = 0;
  for (size_t si = 0; si < shapes.size(); ++si) {
    const auto& [s, count] = shapes[si];
    const std::string cls = ClassOf(s, learner.batch_size * spec.n_agents, acting_rows);
    auto& cm = class_ms[cls];
    cm.resize(nb, 0.0);
    std::printf("%s%s  %6ld %6ld %6ld %5d %6.2f", s.trans_a ? "T" : "N", s.trans_b ? "T" : "N",
                static_cast<long>(s.m), static_cast<long>(s.n), static_cast<long>(s.k), count,
                100.0 * count * s.flops() / total_flops);
    for (size_t bi = 0; bi < nb; ++bi) {
      std::printf(" %9.1f", s.flops() / best[si][bi] * 1e-9);
      cm[bi] += count * best[si][bi] * 1e3;
      total_ms[bi] += count * best[si][bi] * 1e3;
    }
    const GemmBackend chosen = nn::ChosenGemmBackend(s.trans_a, s.trans_b, s.m, s.n, s.k);
    for (size_t bi = 0; bi < nb; ++bi) {
      if (backends[bi] == chosen) chosen_ms += count * best[si][bi] * 1e3;
    }
    std::printf("  %s\n", cls.c_str());
  }
  std::printf("\nper class, ms per learner step (+ acting step) on each backend:\n");
  double best_per_class = 0;
  for (const auto& [cls, ms] : class_ms) {
    std::printf("%-16s", cls.c_str());
    size_t arg = 0;
    for (size_t bi = 0; bi < nb; ++bi) {
      std::printf(" %s=%.3f", std::string(nn::GemmBackendName(backends[bi])).c_str(), ms[bi]);
      if (ms[bi] < ms[arg]) arg = bi;
    }
    best_per_class += ms[arg];
    std::printf("  fastest=%s\n", std::string(nn::GemmBackendName(backends[arg])).c_str());
  }
  std::printf("scenario=%s", scenario.c_str());
  for (size_t bi = 0; bi < nb; ++bi) {
    std::printf(" step_gemm_ms_%s=%.2f", std::string(nn::GemmBackendName(backends[bi])).c_str(),
                total_ms[bi]);
  }
  std::printf(" best_per_class_ms=%.2f chosen_ms=%.2f gemm=%s\n", best_per_class, chosen_ms,
              std::string(nn::GemmConfiguration()).c_str());
  return 0;
}

}  // namespace
}  // namespace cadp

int main(int argc, char** argv) { return cadp::Main(argc, argv); }
