// bench_nn_throughput: forward + backward of the CADP agent's blocks at the learner's sizes
// (5m_vs_6m: 32 episodes x 5 agents x 71 steps, input 72, hidden 64, 4 heads x 32, 12 actions),
// float32, one thread, on one reused tape (as the learner runs it), products on the GEMM backend
// this build chose (core/nn/gemm.h).
//
// Rows are time-major (core/nn/tensor.h): fc1, the GRU input projection, q/k/v, the attention,
// fc2, the fusion and the Q head each run once over all 71 x 160 rows; only h W_hh^T runs step by
// step. FLOPs are the tape's count of matrix-product work (2 m n k per product, forward and
// backward), so GFLOP/s says how close the engine's overhead lets the pass get to Eigen's GEMM.
//
// Each figure is the fastest of `repeats` passes (argument 1, default 30) after a warm-up, with
// the median wall-clock and thread CPU times beside it: on a machine shared with other jobs the
// wall-clock figures include the time the thread waited for a core, cpu_ms does not. Prints one
// line per block and ends with the wall-clock summary `whole_pass_ms=X whole_pass_gflops=Y
// gemm_gflops=R pass_over_gemm=Y/R gemm=B`: R is the raw rate of the GEMM backend this build
// chose (CADP_GEMM=B) on the whole pass's own products (each shape timed warm and alone, fastest
// of the rounds, the rounds interleaved with whole passes), so Y/R says how much of the GEMM's
// speed the engine keeps once the elementwise work, the attention and the tape are added.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <utility>
#include <vector>

#include "core/nn/gemm.h"
#include "core/nn/gradcheck.h"
#include "core/nn/layers.h"
#include "core/nn/ops.h"
#include "core/nn/optim.h"

namespace cadp::nn {
namespace {

constexpr Index kEpisodes = 32, kAgents = 5, kSteps = 71, kInput = 72, kHidden = 64, kHeads = 4,
                kHeadDim = 32, kActions = 12;
constexpr Index kRowsPerStep = kEpisodes * kAgents;
constexpr Index kRows = kSteps * kRowsPerStep;

double NowMs() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

double ThreadCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

struct Timing {
  double ms;         // fastest wall-clock pass (robust to other processes on a shared machine)
  double median_ms;  // median wall-clock pass
  double cpu_ms;     // median thread CPU time per pass
  double gflop;
};

// Runs `pass` (which returns the tape's FLOP count) `repeats` times after `warmup`.
template <typename Fn>
Timing Measure(Fn pass, int warmup, int repeats) {
  double flops = 0;
  for (int k = 0; k < warmup; ++k) flops = pass();
  std::vector<double> times, cpu;
  for (int k = 0; k < repeats; ++k) {
    const double start = NowMs(), cpu_start = ThreadCpuMs();
    flops = pass();
    times.push_back(NowMs() - start);
    cpu.push_back(ThreadCpuMs() - cpu_start);
  }
  std::sort(times.begin(), times.end());
  std::sort(cpu.begin(), cpu.end());
  return {times.front(), times[times.size() / 2], cpu[cpu.size() / 2], flops * 1e-9};
}

void Report(const char* name, const Timing& t) {
  std::printf(
      "block=%s ms=%.3f median_ms=%.3f cpu_ms=%.3f gflop=%.3f gflops=%.1f cpu_gflops=%.1f\n", name,
      t.ms, t.median_ms, t.cpu_ms, t.gflop, t.gflop / (t.ms * 1e-3), t.gflop / (t.cpu_ms * 1e-3));
}

int Main(int argc, char** argv) {
  const int repeats = argc > 1 ? std::atoi(argv[1]) : 30;
  // `bench_nn_throughput N whole` times only the whole pass (for profiling it alone).
  const bool whole_only = argc > 2 && std::string(argv[2]) == "whole";
  Rng rng(1);
  Linear<float> fc1(kInput, kHidden, true, &rng);
  GRUCell<float> rnn(kHidden, kHidden, &rng);
  MultiHeadSelfAttention<float> att(kInput, kHeads, kHeadDim, &rng);
  Linear<float> fc2(kHeads * kHeadDim, kHidden, true, &rng);
  Linear<float> fc_inter(2 * kHidden, kHidden, true, &rng);
  Linear<float> fc_last0(kHidden, kHidden, true, &rng);
  Linear<float> fc_last2(kHidden, kActions, true, &rng);
  ParameterList<float> params;
  fc1.AppendParameters("fc1", &params);
  rnn.AppendParameters("rnn", &params);
  att.AppendParameters("att", &params);
  fc2.AppendParameters("fc2", &params);
  fc_inter.AppendParameters("fc_inter", &params);
  fc_last0.AppendParameters("fc_last.0", &params);
  fc_last2.AppendParameters("fc_last.2", &params);

  const MatrixF x = RandomMatrix(kRows, kInput, &rng).cast<float>();
  const MatrixF h0 = MatrixF::Zero(kRowsPerStep, kHidden);
  std::vector<int> actions(kRows);
  for (auto& a : actions) a = static_cast<int>(rng.UniformInt(kActions));
  // The pruning loss reads c_ii: a [rows*heads, N] mask of each block's diagonal.
  MatrixF diagonal = MatrixF::Zero(kRows * kHeads, kAgents);
  for (Index r = 0; r < diagonal.rows(); ++r) diagonal(r, r % kAgents) = 1.0f;

  Tape<float> tape;
  // The CADP agent's centralized forward (the `head` advice path) over all rows: Q and the
  // confidences.
  auto agent_forward = [&]() {
    Var<float> xv = tape.InputRef(&x);
    Var<float> e = fc1.Forward(tape, xv, Activation::kRelu);
    Var<float> h = rnn.Unroll(tape, e, tape.InputRef(&h0), kSteps);
    auto advice = att.Forward(tape, xv, kAgents);
    Var<float> m = fc2.Forward(tape, advice.z, Activation::kRelu);
    Var<float> u = fc_inter.Forward(tape, ConcatCols<float>({h, m}), Activation::kRelu);
    Var<float> q = fc_last2.Forward(tape, fc_last0.Forward(tape, u, Activation::kRelu));
    return std::make_pair(q, advice.confidence);
  };
  auto whole_pass = [&]() {
    tape.Reset();
    ZeroGrad(params);
    auto [q, confidence] = agent_forward();
    Var<float> td = Mean(Square(GatherCols(q, actions)));
    Var<float> pruning = Scale(MaskedMean(Log(AddScalar(confidence, 1e-8f)), diagonal), -1.0f);
    tape.Backward(Add(td, pruning));
    return tape.gemm_flops();
  };
  auto gru_block = [&]() {
    tape.Reset();
    ZeroGrad(params);
    Var<float> e = tape.InputRef(&x);
    Var<float> h = rnn.Unroll(tape, SliceCols(e, 0, kHidden), tape.InputRef(&h0), kSteps);
    tape.Backward(Mean(h));
    return tape.gemm_flops();
  };
  auto attention_block = [&]() {
    tape.Reset();
    ZeroGrad(params);
    auto advice = att.Forward(tape, tape.InputRef(&x), kAgents);
    tape.Backward(Add(Mean(advice.z), Mean(Log(advice.confidence))));
    return tape.gemm_flops();
  };
  // The target network's pass: forward only, no gradients recorded.
  auto forward_only = [&]() {
    tape.Reset();
    agent_forward();
    return tape.gemm_flops();
  };
  Adam<float> adam(params, {.lr = 5e-4});
  auto adam_step = [&]() {
    adam.Step();
    return 0.0;
  };

  if (!whole_only) {
    Report("gru_unroll_fwd_bwd", Measure(gru_block, 2, repeats));
    Report("attention_fwd_bwd", Measure(attention_block, 2, repeats));
    const Timing adam_t = Measure(adam_step, 2, repeats);
    std::printf("block=adam_step ms=%.3f params=%zu\n", adam_t.ms, params.size());
    tape.set_grad_enabled(false);
    Report("forward_only_no_grad", Measure(forward_only, 2, repeats));
    tape.set_grad_enabled(true);
  }
  const Timing whole = Measure(whole_pass, 3, repeats);
  Report("whole_pass_fwd_bwd", whole);
  // The raw GEMM rate on the whole pass's own products, in rounds interleaved with passes.
  std::vector<GemmShape> log;
  SetGemmShapeLog(&log);
  whole_pass();
  SetGemmShapeLog(nullptr);
  std::vector<std::pair<GemmShape, int>> shapes;
  for (const GemmShape& sh : log) {
    auto it = std::find_if(shapes.begin(), shapes.end(), [&](auto& p) { return p.first == sh; });
    if (it == shapes.end()) {
      shapes.push_back({sh, 1});
    } else {
      ++it->second;
    }
  }
  std::vector<double> best(shapes.size(), 1e30);
  double pass_ms = whole.ms, gemm_flop = 0;
  for (int round = 0; round < 5; ++round) {
    for (size_t i = 0; i < shapes.size(); ++i) {
      const GemmShape& sh = shapes[i].first;
      const Index ar = sh.trans_a ? sh.k : sh.m, ac = sh.trans_a ? sh.m : sh.k;
      const Index br = sh.trans_b ? sh.n : sh.k, bc = sh.trans_b ? sh.k : sh.n;
      std::vector<float> a(ar * ac, 0.5f), b(br * bc, 0.25f), c(sh.m * sh.n, 0.f);
      const int reps = std::max(3, static_cast<int>(1e-3 * 100e9 / std::max(1.0, sh.flops())));
      Gemm<float>(sh.trans_a, sh.trans_b, sh.m, sh.n, sh.k, a.data(), ac, b.data(), bc, 0.f,
                  c.data(), sh.n);
      const double t0 = NowMs();
      for (int r = 0; r < reps; ++r) {
        Gemm<float>(sh.trans_a, sh.trans_b, sh.m, sh.n, sh.k, a.data(), ac, b.data(), bc, 1.f,
                    c.data(), sh.n);
      }
      best[i] = std::min(best[i], (NowMs() - t0) / reps);
    }
    pass_ms = std::min(pass_ms, Measure(whole_pass, 0, 3).ms);
  }
  double gemm_ms = 0;
  for (size_t i = 0; i < shapes.size(); ++i) {
    gemm_ms += shapes[i].second * best[i];
    gemm_flop += shapes[i].second * shapes[i].first.flops();
  }
  const double gemm_gflops = gemm_flop / (gemm_ms * 1e-3) * 1e-9;
  std::printf("gemm: %zu products of %zu shapes, %.2f GFLOP, %.3f ms at the backend's raw rate\n",
              log.size(), shapes.size(), gemm_flop * 1e-9, gemm_ms);
  std::printf("rows=%lld steps=%lld tape_nodes=%d\n", static_cast<long long>(kRows),
              static_cast<long long>(kSteps), tape.size());
  const double pass_gflops = whole.gflop / (pass_ms * 1e-3);
  std::printf(
      "whole_pass_ms=%.3f whole_pass_gflops=%.1f gemm_gflops=%.1f pass_over_gemm=%.2f "
      "gemm=%s\n",
      pass_ms, pass_gflops, gemm_gflops, pass_gflops / gemm_gflops,
      std::string(GemmConfiguration()).c_str());
  return 0;
}

}  // namespace
}  // namespace cadp::nn

int main(int argc, char** argv) { return cadp::nn::Main(argc, argv); }
