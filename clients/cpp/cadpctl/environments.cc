// cadpctl's environment commands: scenarios, env-spec, env-random (random valid play on a server
// environment) and env-script (the scripted baselines, in-process).
#include <cstdint>
#include <iostream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "clients/cpp/cadpctl/commands.h"
#include "clients/cpp/cadpctl/output.h"
#include "clients/cpp/host.h"
#include "core/envs/registry.h"
#include "core/envs/scripted.h"
#include "core/util/rng.h"

namespace cadp::cadpctl {
namespace {

int Scenarios(Client& client, const Invocation& flags) {
  auto scenarios = client.ListScenarios(flags.String("prefix"));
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

int EnvSpec(Client& client, const std::string& name, const Invocation& flags) {
  auto s = client.GetScenario(name);
  if (!s.ok()) return Fail(s.status());
  if (flags.Bool("json")) {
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

int EnvRandom(Client& client, const std::string& name, const Invocation& flags) {
  const int episodes = flags.Int32("episodes");
  const uint64_t seed = flags.Uint64("seed");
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
  if (flags.Bool("json")) {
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

int EnvScript(const std::string& name, const std::string& policy, const Invocation& flags) {
  const int episodes = flags.Int32("episodes");
  auto r = PlayScriptedEpisodes(name, EnvironmentOptions(), policy, episodes, flags.Uint64("seed"));
  if (!r.ok()) return Fail(r.status());
  if (flags.Bool("json")) {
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

// A simulator of this binary (core/envs) behind cadp::Host's interface.
class NativeHosted final : public HostedEnvironment {
 public:
  explicit NativeHosted(std::unique_ptr<Environment> env) : env_(std::move(env)) {}
  void Reset(std::optional<uint64_t> seed) override { env_->Reset(seed); }
  HostedStep Step(const std::vector<int32_t>& actions) override {
    HostedStep out;
    auto r = env_->Step(actions);
    if (!r.ok()) throw std::runtime_error(std::string(r.status().message()));
    out.reward = r->reward;
    out.terminated = r->terminated;
    out.episode_limit = r->info.episode_limit;
    out.info_values.assign(r->info.values.begin(), r->info.values.end());
    return out;
  }
  std::vector<float> Observations() const override { return env_->Observations(); }
  std::vector<float> State() const override { return env_->State(); }
  std::vector<uint8_t> AvailActions() const override { return env_->AvailActions(); }

 private:
  std::unique_ptr<Environment> env_;
};

int HostNative(Client& client, const std::string& scenario, const Invocation& flags) {
  // The spec as the server reports the same scenario (it has the same simulators compiled in).
  auto listed = client.GetScenario(scenario);
  if (!listed.ok()) return Fail(listed.status());
  HostOptions options;
  options.name = flags.String("name");
  options.description = "cadpctl host " + scenario;
  options.spec = listed->spec();
  options.slots = flags.Int32("slots");
  options.seeded_resets = true;
  const uint64_t seed = flags.Uint64("seed");
  std::vector<std::unique_ptr<Environment>> envs;
  for (int i = 0; i < options.slots; ++i) {
    auto env = MakeEnvironment(scenario, EnvironmentOptions(), seed + i);
    if (!env.ok()) return Fail(env.status());
    envs.push_back(std::move(*env));
  }
  size_t next = 0;
  auto host = Host(client, options, [&]() -> std::unique_ptr<HostedEnvironment> {
    return std::make_unique<NativeHosted>(std::move(envs.at(next++)));
  });
  if (!host.ok()) return Fail(host.status());
  const v1::EnvironmentSpec& sp = (*host)->spec();
  std::cout << absl::StrFormat(
                   "hosting %s as %s (%d slots; agents=%d actions=%d obs=%d "
                   "state=%d limit=%d)\n",
                   scenario, options.name, options.slots, sp.n_agents(), sp.n_actions(),
                   sp.obs_size(), sp.state_size(), sp.episode_limit())
            << std::flush;
  absl::Status ended = (*host)->Wait();
  if (!ended.ok()) return Fail(ended);
  return 0;
}

}  // namespace

CommandGroup EnvironmentCommands() {
  const FlagSpec json = {"json", FlagType::kBool, "false", "", "print JSON"};
  const FlagSpec seed = {"seed", FlagType::kUint64, "0", "S", "environment seed"};
  const FlagSpec episodes = {"episodes", FlagType::kInt32, "10", "K", "episodes to play"};
  return {
      "Environments",
      {
          {"scenarios",
           "",
           "list the registered scenarios with their sizes",
           {{"prefix", FlagType::kString, "", "P", "only names starting with this"}},
           [](Invocation& in) { return Scenarios(in.client(), in); }},
          {"env-spec",
           "NAME",
           "one scenario's spec",
           {json},
           [](Invocation& in) { return EnvSpec(in.client(), in.arg(0), in); }},
          {"env-random",
           "NAME",
           "random valid play on the server: episodes, mean return, win rate",
           {episodes, seed, json},
           [](Invocation& in) { return EnvRandom(in.client(), in.arg(0), in); }},
          {"env-script",
           "NAME POLICY",
           "a scripted baseline, in-process: win rate, mean return and length",
           {episodes, seed, json},
           [](Invocation& in) { return EnvScript(in.arg(0), in.arg(1), in); },
           "  POLICY: random, focus-fire, stop, smac-heuristic or smac-heuristic-rest (combat);\n"
           "  run-and-shoot, pass-then-shoot or pass-and-square (football). In-process: the\n"
           "  scripts read true unit positions, which the API does not expose.\n"},
          {"host",
           "SCENARIO",
           "serve this binary's simulator of SCENARIO to the server as --name (remote/...)",
           {{"name", FlagType::kString, "", "remote/X", "the hosted scenario's name"},
            {"slots", FlagType::kInt32, "2", "K", "environments served at once"},
            {"seed", FlagType::kUint64, "0", "S", "slot i's environment is made with seed S+i"}},
           [](Invocation& in) { return HostNative(in.client(), in.arg(0), in); },
           "  Until the stream ends (Ctrl-C). cadp::Host (clients/cpp/host.h) over an in-process\n"
           "  Environment; the server's resets carry seeds, which it honours. docs/hosted.md.\n"},
      }};
}

}  // namespace cadp::cadpctl
