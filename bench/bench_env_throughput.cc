// bench_env_throughput: environment steps per second, one thread, random valid actions.
//
// Each timed step includes choosing the actions from the mask, Step(), and writing observations,
// state and avail-actions into preallocated buffers (as a training runner does); resets at episode
// ends are included. Each scenario runs 5 times for --seconds each; the best run is reported as
//   scenario=NAME steps_per_s=X
// Usage: bench_env_throughput [--seconds S] [SCENARIO ...]   (default: the combat scenarios of
// the paper and the targets, then the two football scenarios; "all" runs every
// registered combat and football scenario)
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "core/envs/scripted.h"
#include "core/envs/registry.h"
#include "core/util/rng.h"

namespace {

double RunOnce(cadp::Environment& env, double seconds, cadp::Rng& rng) {
  const cadp::EnvironmentSpec& s = env.spec();
  std::vector<float> obs(static_cast<size_t>(s.n_agents) * s.obs_size);
  std::vector<float> state(s.state_size);
  std::vector<uint8_t> avail(static_cast<size_t>(s.n_agents) * s.n_actions);
  std::vector<int32_t> actions(s.n_agents);
  env.Reset();
  env.WriteAvailActions(absl::MakeSpan(avail));
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  long steps = 0;
  double elapsed = 0;
  while (true) {
    for (int batch = 0; batch < 256; ++batch) {
      for (int i = 0; i < s.n_agents; ++i) {
        actions[i] = cadp::RandomAvailableAction(
            absl::MakeConstSpan(avail).subspan(static_cast<size_t>(i) * s.n_actions, s.n_actions),
            rng);
      }
      auto r = env.Step(actions);
      if (!r.ok()) {
        std::fprintf(stderr, "step failed: %s\n", std::string(r.status().message()).c_str());
        std::exit(1);
      }
      ++steps;
      if (r->terminated || r->truncated) env.Reset();
      env.WriteObservations(absl::MakeSpan(obs));
      env.WriteState(absl::MakeSpan(state));
      env.WriteAvailActions(absl::MakeSpan(avail));
    }
    elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    if (elapsed >= seconds) break;
  }
  return steps / elapsed;
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 0.5;
  std::vector<std::string> names;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--seconds") == 0 && i + 1 < argc) {
      seconds = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "all") == 0) {
      for (const cadp::ScenarioInfo& info : cadp::ListScenarios()) {
        if (info.name.rfind("combat/", 0) == 0 || info.name.rfind("football/", 0) == 0) {
          names.push_back(info.name);
        }
      }
    } else {
      names.push_back(argv[i]);
    }
  }
  if (names.empty()) {
    names = {"combat/3m",
             "combat/5m_vs_6m",
             "combat/8m",
             "combat/2s3z",
             "combat/3s5z",
             "combat/3s5z_vs_3s6z",
             "combat/MMM2",
             "combat/27m_vs_30m",
             "combat/6h_vs_8z",
             "combat/corridor",
             "combat/protoss_5_vs_5",
             "combat/2c_vs_64zg",
             "football/academy_3_vs_1_with_keeper",
             "football/academy_counterattack_easy"};
  }
  for (const std::string& name : names) {
    auto env = cadp::MakeEnvironment(name, cadp::EnvironmentOptions(), /*seed=*/1);
    if (!env.ok()) {
      std::fprintf(stderr, "%s: %s\n", name.c_str(), std::string(env.status().message()).c_str());
      return 1;
    }
    cadp::Rng rng(7);
    double best = 0;
    for (int run = 0; run < 5; ++run) best = std::max(best, RunOnce(**env, seconds, rng));
    std::printf("scenario=%s steps_per_s=%.0f\n", name.c_str(), best);
    std::fflush(stdout);
  }
  return 0;
}
