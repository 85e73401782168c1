// cadp-train: a local trainer on the same Run code the server uses.
//
//   cadp-train --preset qmix_cadp --scenario combat/3m --seed 1 [--t_max N]
//              [--set a.b=v ...] [--config run.json] [--data_dir DIR] [--run_id ID]
//   cadp-train --resume --data_dir DIR --run_id ID
//   cadp-train --preset ... --dry_run        (the resolved config and its memory as JSON; no run)
//
// Prints the resolved schedule (a shortened t_max rescales pruning.start_t_env and the epsilon
// anneal the caller left to the preset: ResolveScheduleForTMax), then one progress line per log
// interval, and writes the run directory <data_dir>/runs/<run_id>/ (config.json, status.json,
// metrics.jsonl, checkpoints/). SIGINT or SIGTERM pause the run with a checkpoint and exit 0.
// --resume continues the run stored there from its newest checkpoint (bit-exactly when the
// checkpoints carry the replay buffer: checkpoint.include_replay) with the config in its
// config.json; the other config flags are then ignored. A run that was killed before its first
// checkpoint starts again from t_env 0; a finished one is reported and left alone.
#include <signal.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "core/envs/registry.h"
#include "core/runtime/presets.h"
#include "core/runtime/run.h"
#include "core/util/logging.h"

ABSL_FLAG(std::string, preset, "qmix_cadp",
          "Preset name (qmix_cadp, vdn_cadp, qplex_cadp, qmix, vdn, qplex, iql, ow_qmix, cw_qmix, "
          "qtran)");
ABSL_FLAG(std::string, scenario, "combat/3m", "Scenario, e.g. combat/5m_vs_6m");
ABSL_FLAG(uint64_t, seed, 1, "Random seed");
ABSL_FLAG(int64_t, t_max, 0, "Training env steps (0 = the preset's)");
ABSL_FLAG(std::vector<std::string>, set, {}, "Comma-separated PATH=VALUE overrides (repeatable)");
ABSL_FLAG(std::string, config, "", "A JSON file of config fields, applied before --set");
ABSL_FLAG(std::string, data_dir, "./var/cadp", "Data directory (runs are under runs/)");
ABSL_FLAG(std::string, run_id, "", "Run id (default: <preset>-<scenario>-s<seed>-<time>)");
ABSL_FLAG(bool, resume, false,
          "Continue the run <data_dir>/runs/<run_id> from its newest checkpoint instead of "
          "creating one");
ABSL_FLAG(bool, dry_run, false,
          "Print the resolved config, the preset's, what resolution rescaled and the run's "
          "memory estimate as one JSON object ({\"config\", \"preset_config\", \"rescaled\", "
          "\"memory\"}) and exit without a run");
ABSL_FLAG(std::string, log_level, "warning", "debug, info, warning or error");

namespace {

std::atomic<bool> g_interrupted{false};
void OnSignal(int) { g_interrupted.store(true); }

// A metric with `digits` significant digits, or "-" when the record lacks it.
std::string Field(const cadp::Json& r, const char* key, int digits) {
  const cadp::Json& v = r[key];
  if (v.type() != cadp::Json::Type::kNumber) return "-";
  return absl::StrFormat("%.*g", digits, v.number());
}

// Every --set of the command line, in order. absl keeps only the last occurrence of a repeated
// flag, so `--set a=1 --set b=2` would silently drop a=1; the values are read from argv here
// (both `--set X` and `--set=X`, comma-separated lists split as absl's vector flags do).
std::vector<std::string> SetAssignments(int argc, char** argv) {
  std::vector<std::string> out;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--") break;
    std::string value;
    if ((arg == "--set" || arg == "-set") && i + 1 < argc) {
      value = argv[++i];
    } else if (arg.rfind("--set=", 0) == 0 || arg.rfind("-set=", 0) == 0) {
      value = arg.substr(arg.find('=') + 1);
    } else {
      continue;
    }
    for (absl::string_view part : absl::StrSplit(value, ',', absl::SkipEmpty())) {
      out.emplace_back(part);
    }
  }
  return out;
}

int Fail(const absl::Status& st) {
  std::cerr << "cadp-train: " << absl::StatusCodeToString(st.code()) << ": " << st.message()
            << "\n";
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "cadp-train --preset qmix_cadp --scenario combat/3m --seed 1 [--t_max N] [--set a.b=v]");
  const std::vector<std::string> assignments = SetAssignments(argc, argv);
  absl::ParseCommandLine(argc, argv);
  if (auto level = cadp::ParseLogSeverity(absl::GetFlag(FLAGS_log_level)); level.ok()) {
    cadp::SetLogLevel(*level);
  }
  std::unique_ptr<cadp::Run> run;
  std::string run_id = absl::GetFlag(FLAGS_run_id);
  if (absl::GetFlag(FLAGS_resume)) {
    if (run_id.empty()) {
      return Fail(absl::InvalidArgumentError("--resume needs --run_id (and --data_dir)"));
    }
    const std::string run_dir =
        (std::filesystem::path(absl::GetFlag(FLAGS_data_dir)) / "runs" / run_id).string();
    auto opened = cadp::Run::Open(run_id, run_dir);
    if (!opened.ok()) return Fail(opened.status());
    run = *std::move(opened);
    const cadp::RunStatus s = run->status();
    std::cout << "run " << run_id << " in " << run_dir << " (" << run->config().scenario
              << ", t_max " << run->config().t_max << ") " << cadp::RunStateName(s.state)
              << " at t_env " << s.t_env << std::endl;
    if (s.state != cadp::RunState::kCreated && s.state != cadp::RunState::kPaused) {
      return s.state == cadp::RunState::kFailed ? 1 : 0;  // finished: nothing to continue
    }
  } else {
    auto preset = cadp::PresetConfig(absl::GetFlag(FLAGS_preset), absl::GetFlag(FLAGS_scenario));
    if (!preset.ok()) return Fail(preset.status());
    cadp::RunConfig config = *preset;
    config.seed = absl::GetFlag(FLAGS_seed);
    // Every path the caller chose, in any layer: resolution leaves those alone.
    std::set<std::string> set_paths;
    if (!absl::GetFlag(FLAGS_config).empty()) {
      std::ifstream in(absl::GetFlag(FLAGS_config));
      std::stringstream text;
      text << in.rdbuf();
      if (!in) return Fail(absl::NotFoundError("cannot read " + absl::GetFlag(FLAGS_config)));
      auto json = cadp::Json::Parse(text.str());
      if (!json.ok()) return Fail(json.status());
      if (auto st = cadp::ApplyRunConfigJson(&config, *json); !st.ok()) return Fail(st);
      set_paths = cadp::RunConfigJsonPaths(*json);
    }
    if (absl::GetFlag(FLAGS_t_max) > 0) {
      config.t_max = absl::GetFlag(FLAGS_t_max);
      set_paths.insert("t_max");
    }
    for (const std::string& assignment : assignments) {
      if (auto st = cadp::ApplyRunConfigOverride(&config, assignment); !st.ok()) return Fail(st);
      set_paths.insert(assignment.substr(0, assignment.find('=')));
    }
    const std::vector<cadp::RescaledField> rescaled =
        cadp::ResolveScheduleForTMax(*preset, set_paths, &config);
    if (absl::GetFlag(FLAGS_dry_run)) {
      // What a run of these flags would use (bench/campaign.py records the preset's t_max from
      // it, for the report's evaluation window, and sizes a Slurm task's --mem from "memory").
      if (auto st = cadp::ValidateRunConfig(config); !st.ok()) return Fail(st);
      cadp::Json fields = cadp::Json::Array();
      for (const cadp::RescaledField& f : rescaled) {
        fields.Append(cadp::Json::Object(
            {{"path", f.path}, {"preset_value", f.preset_value}, {"value", f.value}}));
      }
      // The estimate Run::Create admits a run by: the buffers at their full size.
      auto env = cadp::MakeEnvironment(config.scenario,
                                       cadp::EnvironmentOptions(config.env_options), config.seed);
      if (!env.ok()) return Fail(env.status());
      const cadp::RunMemory m = cadp::EstimateRunMemory(config, (*env)->spec());
      const cadp::Json memory = cadp::Json::Object({{"replay_bytes", m.replay_bytes},
                                                    {"batch_bytes", m.batch_bytes},
                                                    {"parameter_bytes", m.parameter_bytes},
                                                    {"total_bytes", m.total()}});
      std::cout << cadp::Json::Object({{"config", cadp::RunConfigToJson(config)},
                                       {"preset_config", cadp::RunConfigToJson(*preset)},
                                       {"rescaled", fields},
                                       {"memory", memory}})
                       .Dump()
                << std::endl;
      return 0;
    }
    if (run_id.empty()) {
      std::string scenario = config.scenario;
      for (char& c : scenario) {
        if (c == '/') c = '-';
      }
      run_id = absl::StrCat(absl::GetFlag(FLAGS_preset), "-", scenario, "-s", config.seed, "-",
                            absl::FormatTime("%Y%m%d-%H%M%S", absl::Now(), absl::UTCTimeZone()));
    }
    const std::string run_dir =
        (std::filesystem::path(absl::GetFlag(FLAGS_data_dir)) / "runs" / run_id).string();
    auto created = cadp::Run::Create(run_id, config, run_dir, absl::GetFlag(FLAGS_preset));
    if (!created.ok()) return Fail(created.status());
    run = *std::move(created);
    std::cout << "run " << run_id << " in " << run_dir << " (" << config.scenario << ", t_max "
              << config.t_max << ")" << std::endl;
    // The schedule the run uses, whether the preset's or rescaled (config.json stores the same).
    std::cout << "schedule: pruning.start_t_env=" << config.pruning.start_t_env
              << " exploration.epsilon_anneal_t_env=" << config.exploration.epsilon_anneal_t_env
              << (rescaled.empty() ? std::string(" (as set)")
                                   : " (rescaled to t_max " + std::to_string(config.t_max) + ": " +
                                         cadp::DescribeRescaledFields(rescaled, *preset) + ")")
              << std::endl;
  }
  const cadp::RunConfig& config = run->config();
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  // Only this process's events are printed (a resumed run's log holds its earlier ones), and the
  // ETA counts the steps made since this process started.
  int64_t next_event = run->NextEventSequence();
  const int64_t t_start = run->status().t_env;
  {
    const cadp::RunState state = run->status().state;
    if (auto st = state == cadp::RunState::kPaused ? run->Resume() : run->Start(); !st.ok()) {
      return Fail(st);
    }
  }

  const absl::Time start = absl::Now();
  bool finished = false;
  while (!finished) {
    if (g_interrupted.load()) {
      std::cout << "interrupted: pausing with a checkpoint" << std::endl;
      run->Pause().IgnoreError();
      break;
    }
    for (const cadp::RunEvent& e : run->Events(next_event, absl::Milliseconds(200), &finished)) {
      next_event = e.sequence + 1;
      if (e.kind == cadp::RunEvent::Kind::kProgress) {
        const cadp::Json& r = e.data;
        const double t = r["t_env"].number();
        const double elapsed = absl::ToDoubleSeconds(absl::Now() - start);
        const double eta = t > t_start ? elapsed * (config.t_max - t) / (t - t_start) : 0;
        std::string test;
        if (r["test_c_battle_won_mean"].type() == cadp::Json::Type::kNumber) {
          test = absl::StrFormat(" test_won C=%.3f D=%.3f", r["test_c_battle_won_mean"].number(),
                                 r["test_d_battle_won_mean"].number());
        } else if (r["test_battle_won_mean"].type() == cadp::Json::Type::kNumber) {
          test = absl::StrFormat(" test_won=%.3f", r["test_battle_won_mean"].number());
        }
        // The TD loss where the algorithm has one by that name, else its total loss (the
        // max_q_learner's qmix_loss + central_loss).
        const bool td = !r["td_loss"].is_null() || r["loss"].is_null();
        std::cout << absl::StrFormat(
                         "t_env=%d episodes=%d phase=%s eps=%.3f return=%s%s %s=%s prune=%s "
                         "self_conf=%s env_steps/s=%.0f eta=%.0fs",
                         static_cast<int64_t>(t), static_cast<int64_t>(r["episode"].number()),
                         r["phase"].string(), r["epsilon"].number(),
                         Field(r, "train_return_mean", 4), test, td ? "td" : "loss",
                         Field(r, td ? "td_loss" : "loss", 4), Field(r, "pruning_loss", 4),
                         Field(r, "self_confidence", 4), r["env_steps_per_s"].number(), eta)
                  << std::endl;
      } else if (e.kind == cadp::RunEvent::Kind::kPhaseChange) {
        std::cout << "phase -> " << e.data["phase"].string()
                  << (e.data["manual"].boolean() ? " (manual)" : " (schedule)") << std::endl;
      } else if (e.kind == cadp::RunEvent::Kind::kFailed) {
        std::cerr << "run failed: " << e.data["error"].string() << std::endl;
      }
    }
  }
  run->Wait();
  const cadp::RunStatus s = run->status();
  std::cout << "run " << run_id << " " << cadp::RunStateName(s.state) << " at t_env " << s.t_env
            << " after " << absl::FormatDuration(absl::Trunc(absl::Now() - start, absl::Seconds(1)))
            << std::endl;
  return s.state == cadp::RunState::kFailed ? 1 : 0;
}
