// cadpctl: the command-line client of cadp-server.
//
//   cadpctl health [--address A]                 exit 0 when the server is SERVING
//   cadpctl scenarios [--prefix P]               list scenarios with their sizes
//   cadpctl env-spec NAME [--json]               one scenario's spec
//   cadpctl env-random NAME --episodes K [--seed S] [--json]
//                                                random valid actions on a server environment;
//                                                prints episodes, mean return, win rate
//   cadpctl env-script NAME POLICY --episodes K [--seed S] [--json]
//                                                a scripted baseline (random, focus-fire, stop),
//                                                run in-process: the scripts read true unit
//                                                positions, which the API does not expose
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "clients/cpp/client.h"
#include "core/envs/combat/scripted.h"
#include "core/util/rng.h"
#include "google/protobuf/util/json_util.h"

ABSL_FLAG(std::string, address, "127.0.0.1:50051", "cadp-server host:port");
ABSL_FLAG(double, timeout_s, 30.0, "Deadline of each call in seconds");
ABSL_FLAG(bool, json, false, "Print JSON");
ABSL_FLAG(std::string, prefix, "", "scenarios: only names starting with this");
ABSL_FLAG(int, episodes, 10, "env-random: episodes to play");
ABSL_FLAG(uint64_t, seed, 0, "env-random: environment and action seed");

namespace cadp {
namespace {

constexpr char kUsage[] =
    "cadpctl COMMAND [ARGS] [--address=HOST:PORT]\n"
    "  health                      exit 0 when the server is SERVING\n"
    "  scenarios [--prefix=P]      list the registered scenarios\n"
    "  env-spec NAME [--json]      one scenario's spec\n"
    "  env-random NAME [--episodes=K] [--seed=S] [--json]\n"
    "                              random valid play: episodes, mean return, win rate\n"
    "  env-script NAME POLICY [--episodes=K] [--seed=S] [--json]\n"
    "                              scripted baseline (random, focus-fire, stop), in-process:\n"
    "                              episodes, win_rate, mean_return, mean_length";

int Fail(const absl::Status& status) {
  std::cerr << "cadpctl: " << absl::StatusCodeToString(status.code()) << ": " << status.message()
            << "\n";
  return 1;
}

std::string ToJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string out;
  if (!google::protobuf::util::MessageToJsonString(message, &out, options).ok()) return "{}";
  return out;
}

int Health(Client& client) {
  auto status = client.Health();
  if (!status.ok()) return Fail(status.status());
  std::cout << *status << "\n";
  return *status == "SERVING" ? 0 : 1;
}

int Scenarios(Client& client) {
  auto scenarios = client.ListScenarios(absl::GetFlag(FLAGS_prefix));
  if (!scenarios.ok()) return Fail(scenarios.status());
  for (const v1::Scenario& s : *scenarios) {
    const v1::EnvironmentSpec& sp = s.spec();
    std::cout << absl::StrFormat(
        "%-28s agents=%-3d actions=%-3d obs=%-4d state=%-4d limit=%-4d %s\n", s.name(),
        sp.n_agents(), sp.n_actions(), sp.obs_size(), sp.state_size(), sp.episode_limit(),
        s.description());
  }
  return 0;
}

int EnvSpec(Client& client, const std::string& name) {
  auto s = client.GetScenario(name);
  if (!s.ok()) return Fail(s.status());
  if (absl::GetFlag(FLAGS_json)) {
    std::cout << ToJson(*s);
    return 0;
  }
  const v1::EnvironmentSpec& sp = s->spec();
  std::cout << s->name() << ": " << s->description() << "\n"
            << "  n_agents       " << sp.n_agents() << "\n"
            << "  n_actions      " << sp.n_actions() << "\n"
            << "  obs_shape      " << sp.obs_size() << "\n"
            << "  state_shape    " << sp.state_size() << "\n"
            << "  episode_limit  " << sp.episode_limit() << "\n"
            << "  unit_dim       " << sp.unit_dim() << "\n"
            << "  actions        " << absl::StrJoin(sp.action_names(), ", ") << "\n";
  for (const v1::ScenarioOption& o : s->options()) {
    std::cout << "  option " << o.name() << " (default " << o.default_value()
              << "): " << o.description() << "\n";
  }
  return 0;
}

int EnvRandom(Client& client, const std::string& name) {
  const int episodes = absl::GetFlag(FLAGS_episodes);
  const uint64_t seed = absl::GetFlag(FLAGS_seed);
  auto created = client.CreateEnvironments(name, 1, seed);
  if (!created.ok()) return Fail(created.status());
  Rng rng(seed);
  double return_sum = 0;
  int wins = 0;
  int64_t steps = 0;
  absl::Status status;
  for (int e = 0; e < episodes && status.ok(); ++e) {
    auto batch = client.ResetEnvironments(created->env_ids);
    while (batch.ok()) {
      std::vector<int32_t> actions(batch->n_agents);
      for (int i = 0; i < batch->n_agents; ++i) {
        std::vector<int32_t> choices;
        for (int a = 0; a < batch->n_actions; ++a) {
          if (batch->avail_actions[i * batch->n_actions + a]) choices.push_back(a);
        }
        actions[i] = choices[rng.UniformInt(choices.size())];
      }
      batch = client.StepEnvironments(created->env_ids, actions);
      if (!batch.ok()) break;
      return_sum += batch->rewards[0];
      ++steps;
      if (batch->done(0)) {
        wins += batch->infos[0].battle_won() ? 1 : 0;
        break;
      }
    }
    if (!batch.ok()) status = batch.status();
  }
  client.CloseEnvironments(created->env_ids).IgnoreError();
  if (!status.ok()) return Fail(status);
  const double mean_return = episodes > 0 ? return_sum / episodes : 0.0;
  const double win_rate = episodes > 0 ? static_cast<double>(wins) / episodes : 0.0;
  if (absl::GetFlag(FLAGS_json)) {
    std::cout << absl::StrFormat(
        "{\"scenario\": \"%s\", \"episodes\": %d, \"mean_return\": %.6f, \"win_rate\": %.6f, "
        "\"mean_length\": %.3f}\n",
        name, episodes, mean_return, win_rate, episodes > 0 ? double(steps) / episodes : 0.0);
  } else {
    std::cout << absl::StrFormat("episodes=%d mean_return=%.4f win_rate=%.4f\n", episodes,
                                 mean_return, win_rate);
  }
  return 0;
}

int EnvScript(const std::string& name, const std::string& policy) {
  const int episodes = absl::GetFlag(FLAGS_episodes);
  auto r = combat::PlayScriptedEpisodes(name, EnvironmentOptions(), policy, episodes,
                                        absl::GetFlag(FLAGS_seed));
  if (!r.ok()) return Fail(r.status());
  if (absl::GetFlag(FLAGS_json)) {
    std::cout << absl::StrFormat(
        "{\"scenario\": \"%s\", \"policy\": \"%s\", \"episodes\": %d, \"win_rate\": %.6f, "
        "\"mean_return\": %.6f, \"mean_length\": %.3f}\n",
        name, policy, r->episodes, r->win_rate, r->mean_return, r->mean_length);
  } else {
    std::cout << absl::StrFormat("episodes=%d win_rate=%.4f mean_return=%.4f mean_length=%.2f\n",
                                 r->episodes, r->win_rate, r->mean_return, r->mean_length);
  }
  return 0;
}

}  // namespace
}  // namespace cadp

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(cadp::kUsage);
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() < 2) {
    std::cerr << cadp::kUsage << "\n";
    return 2;
  }
  const std::string command = args[1];
  cadp::Client client(absl::GetFlag(FLAGS_address), absl::Seconds(absl::GetFlag(FLAGS_timeout_s)));
  if (command == "health" && args.size() == 2) return cadp::Health(client);
  if (command == "scenarios" && args.size() == 2) return cadp::Scenarios(client);
  if (command == "env-spec" && args.size() == 3) return cadp::EnvSpec(client, args[2]);
  if (command == "env-random" && args.size() == 3) return cadp::EnvRandom(client, args[2]);
  if (command == "env-script" && args.size() == 4) return cadp::EnvScript(args[2], args[3]);
  std::cerr << cadp::kUsage << "\n";
  return 2;
}
