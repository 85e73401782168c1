// act_loop: act with a trained run's centralized (CADP(C)) and decentralized (CADP(D)) networks
// on a server-owned environment, step by step, printing each step's actions and reward.
//
//   build/bin/example_act_loop --address 127.0.0.1:50051 [--run_id RUN] [--scenario combat/3m]
//
// Without --run_id it trains a tiny qmix_cadp run first (a few thousand steps: enough for
// weights, not for skill). Output, per mode:
//   mode=c (CADP(C), centralized advice)
//   step=0 actions=[6,7,1] reward=0.0000
//   ...
//   episode_end mode=c steps=37 return=2.3512 battle_won=0
#include <iostream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "clients/cpp/client.h"

ABSL_FLAG(std::string, address, "127.0.0.1:50051", "cadp-server host:port");
ABSL_FLAG(std::string, run_id, "", "A run with weights (default: train a tiny one)");
ABSL_FLAG(std::string, scenario, "combat/3m", "Scenario of the tiny run and the environment");
ABSL_FLAG(int, steps, 200, "Most steps per episode");
ABSL_FLAG(uint64_t, seed, 1, "Environment seed");

namespace {

absl::StatusOr<std::string> TrainTinyRun(cadp::Client& client, const std::string& scenario) {
  auto run = client.CreateRun("qmix_cadp", {},
                              {{"scenario", scenario},
                               {"t_max", "2000"},
                               {"learner.batch_size", "4"},
                               {"agent.hidden_dim", "16"},
                               {"evaluation.test_episodes", "1"}},
                              /*start=*/true);
  if (!run.ok()) return run.status();
  std::cout << "training " << run->run_id() << " on " << scenario << " ..." << std::endl;
  // WatchRun ends when the run does; every unary call still has its deadline.
  absl::Status watched = client.WatchRun(
      run->run_id(), /*from_start=*/true,
      [](const cadp::v1::RunEvent& e) { return !e.has_finished() && !e.has_failed(); });
  if (!watched.ok()) return watched;
  auto done = client.GetRun(run->run_id());
  if (!done.ok()) return done.status();
  if (done->state() != cadp::v1::RUN_STATE_COMPLETED) {
    return absl::InternalError("the tiny run did not complete: " + done->error());
  }
  return run->run_id();
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  cadp::Client client(absl::GetFlag(FLAGS_address), absl::Seconds(30));
  auto fail = [](const absl::Status& s) {
    std::cerr << "act_loop: " << s << "\n";
    return 1;
  };
  std::string run_id = absl::GetFlag(FLAGS_run_id);
  std::string scenario = absl::GetFlag(FLAGS_scenario);
  if (run_id.empty()) {
    auto trained = TrainTinyRun(client, scenario);
    if (!trained.ok()) return fail(trained.status());
    run_id = *trained;
  } else {
    auto run = client.GetRun(run_id);
    if (!run.ok()) return fail(run.status());
    scenario = run->config().scenario();
  }
  auto env = client.CreateEnvironments(scenario, 1, absl::GetFlag(FLAGS_seed));
  if (!env.ok()) return fail(env.status());

  for (auto [mode, name] : {std::pair{cadp::v1::EXECUTION_MODE_CENTRALIZED, "c"},
                            std::pair{cadp::v1::EXECUTION_MODE_DECENTRALIZED, "d"}}) {
    std::cout << "mode=" << name
              << (mode == cadp::v1::EXECUTION_MODE_CENTRALIZED ? " (CADP(C), centralized advice)"
                                                               : " (CADP(D), decentralized)")
              << "\n";
    // A reset starts a new episode for the server-side recurrent state too.
    auto batch = client.ResetEnvironments(env->env_ids);
    if (!batch.ok()) return fail(batch.status());
    cadp::ActOptions options;
    options.mode = mode;
    options.step_environments = true;
    double episode_return = 0;
    for (int t = 0; t < absl::GetFlag(FLAGS_steps); ++t) {
      auto act = client.Act(run_id, env->env_ids, options);
      if (!act.ok()) return fail(act.status());
      const float reward = act->batch.rewards[0];
      episode_return += reward;
      std::cout << absl::StrFormat("step=%d actions=[%s] reward=%.4f\n", t,
                                   absl::StrJoin(act->actions, ","), reward);
      if (act->batch.done(0)) {
        std::cout << absl::StrFormat("episode_end mode=%s steps=%d return=%.4f battle_won=%d\n",
                                     name, t + 1, episode_return,
                                     act->batch.infos[0].battle_won() ? 1 : 0);
        break;
      }
    }
  }
  client.CloseEnvironments(env->env_ids).IgnoreError();
  return 0;
}
