// cadpctl's acting commands: attention and act (a trained run's policy on a server environment),
// session-q (the server's decentralized Act in a client session) and policy-q (an exported
// policy file's forward, no server), the last two on the steps that `act --json` printed.
#include <unistd.h>

#include <cstdint>
#include <iostream>
#include <iterator>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/types/span.h"
#include "clients/cpp/cadpctl/commands.h"
#include "clients/cpp/cadpctl/output.h"
#include "clients/cpp/decentralized_policy.h"
#include "core/util/json.h"
#include "core/util/status_macros.h"

namespace cadp::cadpctl {
namespace {

// The environment scenario for attention/act: --scenario, else the run's.
absl::StatusOr<std::string> RunScenario(Client& client, const std::string& run_id,
                                        const Invocation& flags) {
  if (!flags.String("scenario").empty()) return flags.String("scenario");
  auto run = client.GetRun(run_id);
  if (!run.ok()) return run.status();
  return run->config().scenario();
}

int AttentionCommand(Client& client, const std::string& run_id, const Invocation& flags) {
  auto scenario = RunScenario(client, run_id, flags);
  if (!scenario.ok()) return Fail(scenario.status());
  auto created = client.CreateEnvironments(*scenario, 1, flags.Uint64("seed"));
  if (!created.ok()) return Fail(created.status());
  absl::Status status = client.ResetEnvironments(created->env_ids).status();
  Json json = Json::Object({{"run_id", Json(run_id)}, {"scenario", Json(*scenario)}});
  for (v1::ExecutionMode mode :
       {v1::EXECUTION_MODE_CENTRALIZED, v1::EXECUTION_MODE_DECENTRALIZED}) {
    if (!status.ok()) break;
    auto att = client.GetAttention(run_id, created->env_ids, mode);
    if (!att.ok()) {
      status = att.status();
      break;
    }
    Json heads = Json::Array();
    for (int h = 0; h < att->heads; ++h) {
      if (!flags.Bool("json")) {
        std::cout << absl::StrFormat("mode=%s head=%d\n", ModeName(mode), h);
      }
      Json rows = Json::Array();
      for (int i = 0; i < att->n_agents; ++i) {
        Json row = Json::Array();
        std::string text;
        for (int j = 0; j < att->n_agents; ++j) {
          row.Append(Json(static_cast<double>(att->at(0, h, i, j))));
          absl::StrAppend(&text, j ? " " : "", absl::StrFormat("%.4f", att->at(0, h, i, j)));
        }
        rows.Append(row);
        if (!flags.Bool("json")) std::cout << "  " << text << "\n";
      }
      heads.Append(rows);
    }
    json.Set(ModeName(mode), heads);
  }
  client.CloseEnvironments(created->env_ids).IgnoreError();
  if (!status.ok()) return Fail(status);
  if (flags.Bool("json")) std::cout << json.Dump() << "\n";
  return 0;
}

Json FloatArray(absl::Span<const float> v) {
  Json out = Json::Array();
  for (float x : v) out.Append(Json(static_cast<double>(x)));
  return out;
}

template <typename T>
Json IntArray(const std::vector<T>& v) {
  Json out = Json::Array();
  for (T x : v) out.Append(Json(static_cast<int64_t>(x)));
  return out;
}

int Act(Client& client, const std::string& run_id, const Invocation& flags) {
  auto scenario = RunScenario(client, run_id, flags);
  if (!scenario.ok()) return Fail(scenario.status());
  const std::string mode = flags.String("mode");
  if (mode != "c" && mode != "d" && !mode.empty()) {
    return Fail(absl::InvalidArgumentError("--mode: c or d"));
  }
  ActOptions options;
  options.mode = mode == "c" ? v1::EXECUTION_MODE_CENTRALIZED : v1::EXECUTION_MODE_DECENTRALIZED;
  options.step_environments = true;
  options.return_q_values = true;
  auto created = client.CreateEnvironments(*scenario, 1, flags.Uint64("seed"));
  if (!created.ok()) return Fail(created.status());
  auto batch = client.ResetEnvironments(created->env_ids);
  const bool json = flags.Bool("json");
  Json steps = Json::Array();
  double episode_return = 0;
  absl::Status status = batch.status();
  for (int t = 0; status.ok() && t < flags.Int32("steps"); ++t) {
    auto act = client.Act(run_id, created->env_ids, options);
    if (!act.ok()) {
      status = act.status();
      break;
    }
    const float reward = act->batch.rewards[0];
    episode_return += reward;
    if (json) {
      steps.Append(Json::Object({{"observations", FloatArray(batch->observations)},
                                 {"avail_actions", IntArray(batch->avail_actions)},
                                 {"actions", IntArray(act->actions)},
                                 {"q_values", FloatArray(act->q_values)},
                                 {"reward", Json(static_cast<double>(reward))}}));
    } else {
      std::cout << absl::StrFormat("step=%d actions=[%s] reward=%.4f\n", t,
                                   absl::StrJoin(act->actions, ","), reward);
    }
    const bool done = act->batch.done(0);
    const bool won = act->batch.infos[0].battle_won();
    batch = std::move(act->batch);
    if (done) {
      if (!json) {
        std::cout << absl::StrFormat("episode_end steps=%d return=%.4f battle_won=%d\n", t + 1,
                                     episode_return, won ? 1 : 0);
      }
      break;
    }
  }
  client.CloseEnvironments(created->env_ids).IgnoreError();
  if (!status.ok()) return Fail(status);
  if (json) {
    std::cout << Json::Object({{"run_id", Json(run_id)},
                               {"scenario", Json(*scenario)},
                               {"mode", Json(mode.empty() ? "d" : mode)},
                               {"n_agents", Json(batch->n_agents)},
                               {"n_actions", Json(batch->n_actions)},
                               {"obs_size", Json(batch->obs_size)},
                               {"steps", steps}})
                     .Dump()
              << "\n";
  }
  return 0;
}

// The steps of `act --json`: observations [N*O] and avail_actions [N*A] per step.
struct RecordedSteps {
  std::vector<std::vector<float>> observations;
  std::vector<std::vector<uint8_t>> avail_actions;
};

absl::StatusOr<RecordedSteps> ReadSteps(std::istream& in) {
  const std::string text(std::istreambuf_iterator<char>(in), {});
  ASSIGN_OR_RETURN(Json input, Json::Parse(text));
  RecordedSteps steps;
  for (const Json& step : input["steps"].items()) {
    std::vector<float>& obs = steps.observations.emplace_back();
    for (const Json& x : step["observations"].items())
      obs.push_back(static_cast<float>(x.number()));
    std::vector<uint8_t>& avail = steps.avail_actions.emplace_back();
    for (const Json& x : step["avail_actions"].items()) avail.push_back(x.number() != 0);
  }
  return steps;
}

// Acts greedily, decentralized, on recorded observations in a client session of the server
// (the session path of PolicyService.Act); prints {"q_values": [...], "actions": [...]}.
int SessionQ(Client& client, const std::string& run_id) {
  auto steps = ReadSteps(std::cin);
  if (!steps.ok()) return Fail(steps.status());
  auto run = client.GetRun(run_id);
  if (!run.ok()) return Fail(run.status());
  const int n = run->spec().n_agents();
  const std::string session = absl::StrCat("cadpctl-", getpid());
  ActOptions options;
  options.return_q_values = true;
  Json q_out = Json::Array(), actions_out = Json::Array();
  absl::Status status;
  for (size_t t = 0; t < steps->observations.size() && status.ok(); ++t) {
    auto act = client.ActSession(run_id, session, steps->observations[t], 1, n,
                                 steps->avail_actions[t], /*reset=*/t == 0, options);
    if (!act.ok()) {
      status = act.status();
      break;
    }
    q_out.Append(FloatArray(act->q_values));
    actions_out.Append(IntArray(act->actions));
  }
  if (!steps->observations.empty()) client.CloseSession(run_id, session).IgnoreError();
  if (!status.ok()) return Fail(status);
  std::cout << Json::Object({{"q_values", q_out}, {"actions", actions_out}}).Dump() << "\n";
  return 0;
}

// Reads `act --json` from stdin and runs the file's forward on its observations, with the last
// actions the file's own greedy choices (equal to the server's when the Q-values agree).
int PolicyQ(const std::string& path) {
  auto policy = DecentralizedPolicy::Load(path);
  if (!policy.ok()) return Fail(policy.status());
  auto steps = ReadSteps(std::cin);
  if (!steps.ok()) return Fail(steps.status());
  policy->Reset(1);
  Json q_out = Json::Array(), actions_out = Json::Array();
  for (size_t t = 0; t < steps->observations.size(); ++t) {
    std::vector<float> q;
    auto actions = policy->Act(steps->observations[t], steps->avail_actions[t], &q);
    if (!actions.ok()) return Fail(actions.status());
    q_out.Append(FloatArray(q));
    actions_out.Append(IntArray(*actions));
  }
  std::cout << Json::Object({{"q_values", q_out}, {"actions", actions_out}}).Dump() << "\n";
  return 0;
}

}  // namespace

CommandGroup PolicyCommands() {
  const FlagSpec json = {"json", FlagType::kBool, "false", "", "print JSON"};
  const FlagSpec seed = {"seed", FlagType::kUint64, "0", "S", "environment seed"};
  const FlagSpec scenario = {"scenario", FlagType::kString, "", "S",
                             "the environment's scenario (default the run's)"};
  return {"Policy",
          {
              {"attention",
               "RUN_ID",
               "confidence matrices [H,N,N] after a reset, both modes",
               {scenario, seed, json},
               [](Invocation& in) { return AttentionCommand(in.client(), in.arg(0), in); }},
              {"act",
               "RUN_ID",
               "greedy play on a server environment, step by step",
               {scenario,
                {"mode", FlagType::kString, "", "c|d", "c or d (default d)"},
                {"steps", FlagType::kInt32, "20", "K",
                 "most steps to play (the episode may end sooner)"},
                seed,
                json},
               [](Invocation& in) { return Act(in.client(), in.arg(0), in); }},
              {"session-q",
               "RUN_ID",
               "the server's decentralized session Act on `act --json` from stdin",
               {},
               [](Invocation& in) { return SessionQ(in.client(), in.arg(0)); }},
              {"policy-q",
               "FILE",
               "the file's forward, no server, on `act --json` from stdin",
               {},
               [](Invocation& in) { return PolicyQ(in.arg(0)); }},
          }};
}

}  // namespace cadp::cadpctl
