// bench_rpc_latency: the latency of PolicyService.Act with step_environments from the C++ client,
// next to a bare small RPC measured in the same run, over loopback.
//
// By default it starts the real cadp-server (beside this binary) on 127.0.0.1 port 0 as a child
// process, reads the "listening on" line, trains a short qmix_cadp run on combat/5m_vs_6m (just
// enough learner steps to have weights), then measures:
//   - bare:  EnvironmentService.ListScenarios(prefix "matrix/"), a small reply;
//   - act:   Act(step_environments) on one combat/5m_vs_6m environment, reset (untimed) when an
//            episode ends;
//   - batch: Act(step_environments) over 16 environments per call.
// Counts and time are bounded (--calls, --max_seconds per measurement). The last line is
//   act_step_p50_us=X bare_p50_us=Y ratio=Z
//
//   build/bin/bench_rpc_latency [--address HOST:PORT] [--calls 2000] [--max_seconds 10]
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "clients/cpp/client.h"
#include "core/util/status_macros.h"

ABSL_FLAG(std::string, address, "",
          "A running cadp-server (host:port); empty starts build/bin/cadp-server on port 0");
ABSL_FLAG(std::string, server, "", "cadp-server binary (default: beside this binary)");
ABSL_FLAG(std::string, run_id, "", "Act with this run's weights instead of training one");
ABSL_FLAG(int, calls, 2000, "Most timed calls per measurement");
ABSL_FLAG(double, max_seconds, 10.0, "Most seconds per measurement");
ABSL_FLAG(int, batch_envs, 16, "Environments per call in the batched measurement");
ABSL_FLAG(std::string, scenario, "combat/5m_vs_6m", "Scenario of the run and the environments");

namespace cadp {
namespace {

constexpr int kWarmup = 50;

// A cadp-server child process on a free loopback port with a temporary data dir.
class ServerChild {
 public:
  ~ServerChild() { Stop(); }

  absl::Status Start(const std::string& binary) {
    char dir[] = "/tmp/cadp_bench_rpc_XXXXXX";
    if (mkdtemp(dir) == nullptr) return absl::InternalError("mkdtemp failed");
    data_dir_ = dir;
    int fds[2];
    if (pipe(fds) != 0) return absl::InternalError("pipe failed");
    pid_ = fork();
    if (pid_ < 0) return absl::InternalError("fork failed");
    if (pid_ == 0) {
      dup2(fds[1], STDOUT_FILENO);
      close(fds[0]);
      close(fds[1]);
      const std::string data = absl::StrCat("--data_dir=", data_dir_);
      execl(binary.c_str(), binary.c_str(), "--address=127.0.0.1:0", data.c_str(),
            "--log_level=warning", static_cast<char*>(nullptr));
      std::_Exit(127);
    }
    close(fds[1]);
    // The pipe stays open until Stop, so later writes of the server never meet a closed pipe
    // (it prints little after this line; the pipe buffer holds it).
    out_ = fdopen(fds[0], "r");
    char line[512];
    const bool got = std::fgets(line, sizeof(line), out_) != nullptr;
    const std::string text = got ? line : "";
    const size_t at = text.find("listening on ");
    if (at == std::string::npos) {
      return absl::UnavailableError(absl::StrCat(binary, " did not start: '", text, "'"));
    }
    const std::string rest = text.substr(at + 13);
    address_ = rest.substr(0, rest.find_first_of(" \n"));
    return absl::OkStatus();
  }

  void Stop() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      waitpid(pid_, &status, 0);
      pid_ = -1;
    }
    if (out_ != nullptr) {
      std::fclose(out_);
      out_ = nullptr;
    }
    if (!data_dir_.empty()) {
      std::error_code ignored;
      std::filesystem::remove_all(data_dir_, ignored);
      data_dir_.clear();
    }
  }

  const std::string& address() const { return address_; }

 private:
  pid_t pid_ = -1;
  FILE* out_ = nullptr;
  std::string data_dir_, address_;
};

struct Stats {
  int calls = 0;
  double p50 = 0, p99 = 0, mean = 0;
};

Stats Summarize(std::vector<double> us) {
  Stats s;
  s.calls = static_cast<int>(us.size());
  if (us.empty()) return s;
  std::sort(us.begin(), us.end());
  auto at = [&](double q) { return us[static_cast<size_t>(q * (us.size() - 1) + 0.5)]; };
  s.p50 = at(0.50);
  s.p99 = at(0.99);
  for (double u : us) s.mean += u / us.size();
  return s;
}

// Times `call` up to --calls times or --max_seconds, after kWarmup untimed calls; `prepare`
// (untimed) runs before each call.
absl::StatusOr<Stats> Measure(const std::function<absl::Status()>& call,
                              const std::function<absl::Status()>& prepare = nullptr) {
  std::vector<double> us;
  const int calls = absl::GetFlag(FLAGS_calls);
  const absl::Time end = absl::Now() + absl::Seconds(absl::GetFlag(FLAGS_max_seconds));
  for (int k = 0; k < kWarmup + calls && absl::Now() < end; ++k) {
    if (prepare) {
      if (absl::Status s = prepare(); !s.ok()) return s;
    }
    const absl::Time t0 = absl::Now();
    absl::Status status = call();
    const double elapsed = absl::ToDoubleMicroseconds(absl::Now() - t0);
    if (!status.ok()) return status;
    if (k >= kWarmup) us.push_back(elapsed);
  }
  return Summarize(std::move(us));
}

absl::StatusOr<std::string> TrainTinyRun(Client& client) {
  const std::string scenario = absl::GetFlag(FLAGS_scenario);
  auto run = client.CreateRun("qmix_cadp", {},
                              {{"scenario", scenario},
                               {"t_max", "2000"},
                               {"learner.batch_size", "4"},
                               {"evaluation.test_episodes", "1"},
                               {"log_interval_t_env", "1000"}},
                              /*start=*/true);
  if (!run.ok()) return run.status();
  const absl::Time t0 = absl::Now();
  while (true) {
    auto now = client.GetRun(run->run_id());
    if (!now.ok()) return now.status();
    if (now->state() == v1::RUN_STATE_COMPLETED) {
      std::cout << absl::StrFormat("run: %s (qmix_cadp, %s) completed t_env=%d in %.1f s\n",
                                   now->run_id(), scenario, now->t_env(),
                                   absl::ToDoubleSeconds(absl::Now() - t0));
      return now->run_id();
    }
    if (now->state() == v1::RUN_STATE_FAILED || now->state() == v1::RUN_STATE_STOPPED) {
      return absl::InternalError(absl::StrCat("run ", now->run_id(), " ended ",
                                              v1::RunState_Name(now->state()), ": ", now->error()));
    }
    if (absl::Now() - t0 > absl::Minutes(5)) {
      return absl::DeadlineExceededError("the run did not complete in 5 minutes");
    }
    absl::SleepFor(absl::Milliseconds(100));
  }
}

// Act with step_environments on `count` environments; finished episodes are reset between calls,
// untimed (the call after a reset is still timed: it is an ordinary first step). With `bare`,
// one bare call is timed between Act calls, so that both see the same machine load.
absl::StatusOr<Stats> MeasureAct(Client& client, const std::string& run_id, int count,
                                 int* episodes, Stats* bare = nullptr) {
  std::vector<double> bare_us;
  auto created = client.CreateEnvironments(absl::GetFlag(FLAGS_scenario), count, /*seed=*/1);
  if (!created.ok()) return created.status();
  const std::vector<std::string> ids = created->env_ids;
  if (auto reset = client.ResetEnvironments(ids); !reset.ok()) return reset.status();
  ActOptions options;
  options.mode = v1::EXECUTION_MODE_DECENTRALIZED;
  options.step_environments = true;
  std::vector<std::string> to_reset;
  auto stats = Measure(
      [&]() -> absl::Status {
        auto act = client.Act(run_id, ids, options);
        if (!act.ok()) return act.status();
        for (size_t e = 0; e < ids.size(); ++e) {
          if (act->batch.done(e)) to_reset.push_back(ids[e]);
        }
        return absl::OkStatus();
      },
      [&]() -> absl::Status {
        if (bare != nullptr) {
          const absl::Time t0 = absl::Now();
          RETURN_IF_ERROR(client.ListScenarios("matrix/").status());
          bare_us.push_back(absl::ToDoubleMicroseconds(absl::Now() - t0));
        }
        if (to_reset.empty()) return absl::OkStatus();
        *episodes += static_cast<int>(to_reset.size());
        absl::Status s = client.ResetEnvironments(to_reset).status();
        to_reset.clear();
        return s;
      });
  client.CloseEnvironments(ids).IgnoreError();
  if (bare != nullptr) {
    bare_us.erase(bare_us.begin(), bare_us.begin() + std::min<size_t>(kWarmup, bare_us.size()));
    *bare = Summarize(std::move(bare_us));
  }
  return stats;
}

}  // namespace
}  // namespace cadp

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  using cadp::Client;
  cadp::ServerChild child;
  std::string address = absl::GetFlag(FLAGS_address);
  if (address.empty()) {
    std::string binary = absl::GetFlag(FLAGS_server);
    if (binary.empty()) {
      binary = (std::filesystem::absolute(argv[0]).lexically_normal().parent_path() / "cadp-server")
                   .string();
    }
    if (absl::Status s = child.Start(binary); !s.ok()) {
      std::cerr << "bench_rpc_latency: " << s << "\n";
      return 1;
    }
    address = child.address();
    std::cout << "server: started " << binary << " on " << address << "\n";
  }
  Client client(address, absl::Seconds(30));
  auto fail = [&](const absl::Status& s) {
    std::cerr << "bench_rpc_latency: " << s << "\n";
    return 1;
  };
  std::string run_id = absl::GetFlag(FLAGS_run_id);
  if (run_id.empty()) {
    auto trained = cadp::TrainTinyRun(client);
    if (!trained.ok()) return fail(trained.status());
    run_id = *trained;
  }

  // The bare RPC and single-environment Act calls alternate, so both meet the same load.
  int episodes = 0;
  cadp::Stats bare;
  auto act = cadp::MeasureAct(client, run_id, 1, &episodes, &bare);
  if (!act.ok()) return fail(act.status());
  std::cout << absl::StrFormat(
      "bare ListScenarios(prefix=matrix/): calls=%d p50_us=%.1f p99_us=%.1f\n", bare.calls,
      bare.p50, bare.p99);
  std::cout << absl::StrFormat(
      "act step 1 env (%s): calls=%d p50_us=%.1f p99_us=%.1f episodes_ended=%d\n",
      absl::GetFlag(FLAGS_scenario), act->calls, act->p50, act->p99, episodes);
  episodes = 0;
  const int b = absl::GetFlag(FLAGS_batch_envs);
  auto batched = cadp::MeasureAct(client, run_id, b, &episodes);
  if (!batched.ok()) return fail(batched.status());
  std::cout << absl::StrFormat(
      "act step %d envs per call: calls=%d p50_us=%.1f p99_us=%.1f per_env_step_us=%.1f "
      "episodes_ended=%d\n",
      b, batched->calls, batched->p50, batched->p99, batched->p50 / b, episodes);
  child.Stop();
  std::cout << absl::StrFormat("act_step_p50_us=%.1f bare_p50_us=%.1f ratio=%.2f\n", act->p50,
                               bare.p50, bare.p50 > 0 ? act->p50 / bare.p50 : 0.0);
  return 0;
}
