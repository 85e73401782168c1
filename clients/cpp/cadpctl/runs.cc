// cadpctl's run commands: train, watch, runs, eval, metrics, and the run's controls (pause,
// resume, stop, delete, checkpoint, phase).
#include <unistd.h>

#include <cctype>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/cpp/cadpctl/commands.h"
#include "clients/cpp/cadpctl/output.h"
#include "core/util/json.h"
#include "google/protobuf/util/json_util.h"

namespace cadp::cadpctl {
namespace {

std::string Lower(const std::string& s) {
  std::string out = s;
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// "RUN_STATE_COMPLETED" -> "completed".
std::string ShortName(const std::string& enum_name, const std::string& prefix) {
  return Lower(enum_name.compare(0, prefix.size(), prefix) == 0 ? enum_name.substr(prefix.size())
                                                                : enum_name);
}

std::string StateName(v1::RunState s) { return ShortName(v1::RunState_Name(s), "RUN_STATE_"); }

std::string PhaseName(v1::Phase p) { return ShortName(v1::Phase_Name(p), "PHASE_"); }

// A metric by name, "-" when the record lacks it.
std::string Metric(const v1::MetricPoint& m, const std::string& key, const char* format) {
  auto it = m.values().find(key);
  if (it == m.values().end() || !std::isfinite(it->second)) return "-";
  return absl::StrFormat(format, it->second);
}

// One line per event; progress lines are live (overwritten in place) on a terminal.
int Watch(Client& client, const std::string& run_id, const Invocation& flags) {
  auto run = client.GetRun(run_id);
  if (!run.ok()) return Fail(run.status());
  const int64_t t_max = run->config().t_max();
  const bool tty = isatty(STDOUT_FILENO);
  bool open_line = false;
  auto line = [&](const std::string& text, bool live) {
    if (tty && open_line) std::cout << "\r\033[K";
    std::cout << text << (tty && live ? "" : "\n") << std::flush;
    open_line = tty && live;
  };
  int rc = 0;
  v1::RunState final_state = v1::RUN_STATE_UNSPECIFIED;
  absl::Status status =
      client.WatchRun(run_id, flags.Bool("from_start"), [&](const v1::RunEvent& e) {
        if (e.has_progress()) {
          const v1::MetricPoint& m = e.progress().metrics();
          line(absl::StrFormat(
                   "t_env=%d/%d (%.1f%%) episode=%d phase=%s epsilon=%.3f return=%s won=%s "
                   "td_loss=%s self_conf=%s steps_per_s=%s",
                   e.t_env(), t_max, t_max > 0 ? 100.0 * e.t_env() / t_max : 0.0, m.episode(),
                   PhaseName(m.phase()), e.progress().epsilon(),
                   Metric(m, "train_return_mean", "%.3f"),
                   Metric(m, "train_battle_won_mean", "%.3f"), Metric(m, "td_loss", "%.4g"),
                   Metric(m, "self_confidence", "%.3f"), Metric(m, "env_steps_per_s", "%.0f")),
               true);
        } else if (e.has_evaluation()) {
          const v1::EvaluationResult& r = e.evaluation();
          line(absl::StrFormat("eval t_env=%d mode=%s episodes=%d battle_won_mean=%.3f "
                               "return_mean=%.3f",
                               e.t_env(), ModeName(r.mode()), r.episodes(), r.battle_won_mean(),
                               r.return_mean()),
               false);
        } else if (e.has_phase_change()) {
          line(
              absl::StrFormat("phase t_env=%d %s%s", e.t_env(), PhaseName(e.phase_change().phase()),
                              e.phase_change().manual() ? " (manual)" : ""),
              false);
        } else if (e.has_checkpoint()) {
          line(absl::StrFormat("checkpoint t_env=%d %s", e.checkpoint().t_env(),
                               e.checkpoint().path()),
               false);
        } else if (e.has_finished()) {
          final_state = e.finished().state();
          line(absl::StrFormat("finished t_env=%d state=%s", e.t_env(), StateName(final_state)),
               false);
          return false;
        } else if (e.has_failed()) {
          final_state = v1::RUN_STATE_FAILED;
          line(absl::StrFormat("failed t_env=%d error=%s", e.t_env(), e.failed().error()), false);
          rc = 1;
          return false;
        }
        return true;
      });
  if (open_line) std::cout << "\n";
  if (!status.ok()) return Fail(status);
  if (final_state == v1::RUN_STATE_UNSPECIFIED) {
    // The stream ended without a final event (a run that ended before this server started).
    auto now = client.GetRun(run_id);
    if (!now.ok()) return Fail(now.status());
    std::cout << absl::StrFormat("finished t_env=%d state=%s\n", now->t_env(),
                                 StateName(now->state()));
    final_state = now->state();
  }
  return final_state == v1::RUN_STATE_FAILED ? 1 : rc;
}

int Train(Client& client, const Invocation& flags) {
  v1::RunConfig config;
  if (const std::string path = flags.String("config"); !path.empty()) {
    std::ifstream in(path);
    if (!in) return Fail(absl::NotFoundError(absl::StrCat("--config: cannot read ", path)));
    const std::string text(std::istreambuf_iterator<char>(in), {});
    auto parsed = google::protobuf::util::JsonStringToMessage(text, &config);
    if (!parsed.ok()) {
      return Fail(absl::InvalidArgumentError(
          absl::StrCat("--config ", path, ": ", std::string(parsed.message()))));
    }
  }
  if (!flags.String("scenario").empty()) config.set_scenario(flags.String("scenario"));
  if (flags.Int64("t_max") > 0) config.set_t_max(flags.Int64("t_max"));
  std::map<std::string, std::string> overrides;
  const std::vector<std::string>& sets = flags.List("set");
  for (const std::string& s : sets) {
    for (absl::string_view item : absl::StrSplit(s, ',', absl::SkipEmpty())) {
      const size_t eq = item.find('=');
      if (eq == absl::string_view::npos || eq == 0) {
        return Fail(absl::InvalidArgumentError(
            absl::StrCat("--set ", std::string(item), ": expected PATH=VALUE")));
      }
      overrides[std::string(item.substr(0, eq))] = std::string(item.substr(eq + 1));
    }
  }
  auto run = client.CreateRun(flags.String("preset"), config, overrides, /*start=*/true);
  if (!run.ok()) return Fail(run.status());
  std::cout << run->run_id() << "\n" << std::flush;
  if (flags.Bool("watch")) return Watch(client, run->run_id(), flags);
  return 0;
}

int Runs(Client& client, const Invocation& flags) {
  auto runs = client.ListRuns();
  if (!runs.ok()) return Fail(runs.status());
  if (flags.Bool("json")) {
    v1::ListRunsResponse all;
    for (const v1::Run& r : *runs) *all.add_runs() = r;
    std::cout << ToJson(all);
    return 0;
  }
  std::cout << absl::StrFormat("%-24s %-10s %-12s %-20s %-21s %-9s %s\n", "RUN_ID", "STATE",
                               "PRESET", "SCENARIO", "T_ENV/T_MAX", "PHASE", "CREATED");
  for (const v1::Run& r : *runs) {
    std::cout << absl::StrFormat("%-24s %-10s %-12s %-20s %-21s %-9s %s\n", r.run_id(),
                                 StateName(r.state()), r.preset(), r.config().scenario(),
                                 absl::StrCat(r.t_env(), "/", r.config().t_max()),
                                 PhaseName(r.phase()), r.created_at());
  }
  return 0;
}

int Eval(Client& client, const std::string& run_id, const Invocation& flags) {
  const std::string mode = flags.String("mode");
  std::vector<v1::ExecutionMode> modes;
  if (mode == "c") {
    modes = {v1::EXECUTION_MODE_CENTRALIZED};
  } else if (mode == "d") {
    modes = {v1::EXECUTION_MODE_DECENTRALIZED};
  } else if (mode != "both" && !mode.empty()) {
    return Fail(absl::InvalidArgumentError("--mode: c, d or both"));
  }
  // --episodes is 10 unless given, as when eval shared env-random's flag (0 = the run's
  // test_episodes).
  auto results = client.Evaluate(run_id, modes, flags.Int32("episodes"));
  if (!results.ok()) return Fail(results.status());
  if (flags.Bool("json")) {
    Json out = Json::Array();
    for (const v1::EvaluationResult& r : *results) {
      out.Append(Json::Object({{"mode", Json(ModeName(r.mode()))},
                               {"episodes", Json(r.episodes())},
                               {"battle_won_mean", Json(r.battle_won_mean())},
                               {"return_mean", Json(r.return_mean())},
                               {"episode_length_mean", Json(r.episode_length_mean())}}));
    }
    std::cout << Json::Object({{"run_id", Json(run_id)}, {"results", out}}).Dump() << "\n";
    return 0;
  }
  for (const v1::EvaluationResult& r : *results) {
    std::cout << absl::StrFormat(
        "mode=%s episodes=%d battle_won_mean=%.4f return_mean=%.4f episode_length_mean=%.2f\n",
        ModeName(r.mode()), r.episodes(), r.battle_won_mean(), r.return_mean(),
        r.episode_length_mean());
  }
  return 0;
}

void PrintRun(const v1::Run& r) {
  std::cout << absl::StrFormat("%s state=%s phase=%s%s t_env=%d\n", r.run_id(),
                               StateName(r.state()), PhaseName(r.phase()),
                               r.phase_manual() ? " (manual)" : "", r.t_env());
}

// pause, resume, stop, delete, checkpoint: one call each; prints the run's line.
int RunControl(Client& client, const std::string& command, const std::string& run_id) {
  absl::StatusOr<v1::Run> run;
  if (command == "pause") {
    run = client.PauseRun(run_id);
  } else if (command == "resume") {
    run = client.ResumeRun(run_id);
  } else if (command == "stop") {
    run = client.StopRun(run_id);
  } else if (command == "delete") {
    absl::Status status = client.DeleteRun(run_id);
    if (!status.ok()) return Fail(status);
    std::cout << run_id << " deleted\n";
    return 0;
  } else {
    auto saved = client.SaveCheckpoint(run_id);
    if (!saved.ok()) return Fail(saved.status());
    std::cout << absl::StrFormat("%s checkpoint t_env=%d %s\n", run_id, saved->t_env(),
                                 saved->path());
    return 0;
  }
  if (!run.ok()) return Fail(run.status());
  PrintRun(*run);
  return 0;
}

int SetPhaseCommand(Client& client, const std::string& run_id, const std::string& phase) {
  if (phase != "advising" && phase != "pruning") {
    return Fail(absl::InvalidArgumentError("phase: advising or pruning"));
  }
  auto run = client.SetPhase(run_id, phase == "pruning" ? v1::PHASE_PRUNING : v1::PHASE_ADVISING);
  if (!run.ok()) return Fail(run.status());
  PrintRun(*run);
  return 0;
}

int Metrics(Client& client, const std::string& run_id, const Invocation& flags) {
  auto points = client.GetMetrics(run_id);
  if (!points.ok()) return Fail(points.status());
  for (const v1::MetricPoint& m : *points) {
    if (flags.Bool("json")) {
      Json line = Json::Object({{"t_env", Json(m.t_env())},
                                {"episode", Json(m.episode())},
                                {"phase", Json(PhaseName(m.phase()))}});
      std::map<std::string, double> sorted(m.values().begin(), m.values().end());
      for (const auto& [key, value] : sorted) line.Set(key, Json(value));
      std::cout << line.Dump() << "\n";
    } else {
      std::cout << absl::StrFormat(
          "t_env=%d episode=%d phase=%s return=%s td_loss=%s "
          "test_c_won=%s test_d_won=%s\n",
          m.t_env(), m.episode(), PhaseName(m.phase()), Metric(m, "train_return_mean", "%.3f"),
          Metric(m, "td_loss", "%.4g"), Metric(m, "test_c_battle_won_mean", "%.3f"),
          Metric(m, "test_d_battle_won_mean", "%.3f"));
    }
  }
  return 0;
}

int Control(Invocation& in) { return RunControl(in.client(), in.command(), in.arg(0)); }

}  // namespace

CommandGroup RunCommands() {
  const FlagSpec json = {"json", FlagType::kBool, "false", "", "print JSON"};
  return {
      "Runs",
      {
          {"train",
           "",
           "create and start a run; prints its id",
           {{"scenario", FlagType::kString, "", "S", "the run's scenario (default the preset's)"},
            {"preset", FlagType::kString, "qmix_cadp", "P", "preset (ListPresets)"},
            {"config", FlagType::kString, "", "FILE.json",
             "a JSON file holding a partial RunConfig (proto field names), merged over the preset "
             "before --scenario, --t_max and --set"},
            {"t_max", FlagType::kInt64, "0", "T",
             "environment steps of training (0 = the preset's)"},
            {"set", FlagType::kList, "", "a.b=v",
             "field-path overrides a.b=v; repeat the flag or separate with commas"},
            {"watch", FlagType::kBool, "false", "", "follow the run until it ends"},
            {"from_start", FlagType::kBool, "true", "",
             "with --watch: replay the run's past events first"}},
           [](Invocation& in) { return Train(in.client(), in); }},
          {"watch",
           "RUN_ID",
           "a progress line per event until the run ends",
           {{"from_start", FlagType::kBool, "true", "", "replay the run's past events first"}},
           [](Invocation& in) { return Watch(in.client(), in.arg(0), in); }},
          {"runs",
           "",
           "the server's runs, oldest first",
           {json},
           [](Invocation& in) { return Runs(in.client(), in); }},
          {"eval",
           "RUN_ID",
           "greedy test episodes per mode",
           {{"mode", FlagType::kString, "", "c|d|both", "c, d or both (default both)"},
            {"episodes", FlagType::kInt32, "10", "K",
             "test episodes per mode (0 = the run's test_episodes)"},
            json},
           [](Invocation& in) { return Eval(in.client(), in.arg(0), in); }},
          {"metrics",
           "RUN_ID",
           "the run's metrics records (JSON lines with --json)",
           {json},
           [](Invocation& in) { return Metrics(in.client(), in.arg(0), in); }},
          {"pause", "RUN_ID", "RUNNING -> PAUSED; prints the run's state", {}, Control},
          {"resume", "RUN_ID", "PAUSED -> RUNNING; prints the run's state", {}, Control},
          {"stop",
           "RUN_ID",
           "end the run for good (its weights stay for acting and export)",
           {},
           Control},
          {"delete", "RUN_ID", "stop the run and delete it and its directory", {}, Control},
          {"checkpoint",
           "RUN_ID",
           "write a checkpoint now; prints its t_env and path",
           {},
           Control},
          {"phase",
           "RUN_ID advising|pruning",
           "set the CADP phase from now on (the schedule no longer does)",
           {},
           [](Invocation& in) { return SetPhaseCommand(in.client(), in.arg(0), in.arg(1)); }},
      }};
}

}  // namespace cadp::cadpctl
