// bench_file_formats: the text and file formats the tree writes through a library, each next to
// the library used directly, measured in the same run (docs/architecture.md, "Libraries we use and
// code we keep"):
//   - json: cadp::Json::Parse (nlohmann/json's parser feeding our value) and Json::Dump (ours)
//     against nlohmann::ordered_json's own parse and dump, on a metrics.jsonl record, a config.json
//     and a 320 KB document (that config 200 times in an array); same_text says whether
//     nlohmann's dump writes the bytes ours does, numbers_changed how many numbers it writes
//     differently;
//   - npz: WriteNpz then ReadNpz of a policy file shaped like a CADP agent's for combat/5m_vs_6m
//     (hidden 64; 160 KB) and of one with hidden 256 (1.8 MB), in a temporary folder.
// Each figure is the best of 5 rounds of at least --seconds each, in microseconds per call.
// bench/file_formats_ab.py runs this benchmark built against another commit's json.cc and npz.cc
// beside this tree's and prints the ratios. The last line is
//   json_parse_us=X json_dump_us=Y npz_write_us=Z npz_read_us=W   (the metrics record; hidden 64)
//
//   build/bin/bench_file_formats [--seconds 0.2]
#include <malloc.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "clients/cpp/npz.h"
#include "core/util/json.h"

namespace {

double seconds_per_round = 0.2;
size_t sink = 0;  // what the timed calls produce, so that none is optimised away

// A record of a qmix run's metrics.jsonl and that run's config.json, as cadp-train wrote them.
constexpr char kMetricsRecord[] =
    R"({"t_env":251,"episode":9,"phase":"advising","epsilon":0.52310000000000001,)"
    R"("train_return_mean":2.5327244930797153,"train_battle_won_mean":0,)"
    R"("train_ep_length_mean":27.888888888888889,"td_loss":0.082726902017990753,)"
    R"("grad_norm":0.71207262533070581,"q_taken_mean":-0.15364087631570658,)"
    R"("target_mean":0.010922123645551418,"env_steps_per_s":9400.4582479957735,)"
    R"("learner_steps_per_s":224.71214935448063,"test_return_mean":3.0136986374855042,)"
    R"("test_battle_won_mean":0,"test_ep_length_mean":25.25})";
constexpr char kConfig[] = R"({
  "scenario": "combat/3m",
  "env_options": {},
  "seed": 1,
  "t_max": 4000,
  "agent": {
    "kind": "AGENT_KIND_RNN",
    "hidden_dim": 16,
    "attention_heads": 2,
    "attention_embed_dim": 8,
    "advice_path": "ADVICE_PATH_HEAD",
    "input_last_action": true,
    "input_agent_id": true,
    "mask_dead_agents": false
  },
  "mixer": {
    "kind": "MIXER_KIND_QMIX",
    "embed_dim": 8,
    "hypernet_layers": 1,
    "hypernet_embed": 64,
    "qplex_attention_heads": 4,
    "qplex_attention_embed": 64,
    "qplex_adv_hypernet_layers": 1,
    "qplex_weighted_head": false,
    "qplex_weights": "QPLEX_WEIGHTS_QATTEN",
    "qplex_adv_hypernet_embed": 64,
    "qplex_num_kernel": 4,
    "qplex_state_bias": true,
    "qplex_attend_reg_coef": 0.001
  },
  "learner": {
    "optimizer": "OPTIMIZER_ADAM",
    "lr": 0.00050000000000000001,
    "gamma": 0.98999999999999999,
    "batch_size": 4,
    "buffer_size": 64,
    "target_update_interval_episodes": 20,
    "grad_norm_clip": 10,
    "double_q": true,
    "td_lambda": 0,
    "optim_alpha": 0.98999999999999999,
    "optim_eps": 1.0000000000000001e-05
  },
  "exploration": {
    "epsilon_start": 1,
    "epsilon_finish": 0.050000000000000003,
    "epsilon_anneal_t_env": 500
  },
  "pruning": {
    "alpha": 0,
    "start_t_env": 1500,
    "normalization": "PRUNING_NORMALIZATION_MEAN_ENTRIES"
  },
  "evaluation": {
    "test_interval": 400,
    "test_episodes": 4
  },
  "runner": {
    "parallel_envs": 1
  },
  "checkpoint": {
    "interval_t_env": 300,
    "keep": 1,
    "include_replay": true
  },
  "log_interval_t_env": 250
})";

// Microseconds per call of f(), the best of 5 rounds.
template <typename F>
double MicrosPerCall(F f) {
  using Clock = std::chrono::steady_clock;
  double best = 1e30;
  for (int round = 0; round < 5; ++round) {
    const auto start = Clock::now();
    long calls = 0;
    double elapsed = 0;
    do {
      for (int k = 0; k < 16; ++k) f();
      calls += 16;
      elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    } while (elapsed < seconds_per_round);
    best = std::min(best, elapsed / calls);
  }
  return best * 1e6;
}

void Fail(const std::string& what) {
  std::fprintf(stderr, "bench_file_formats: %s\n", what.c_str());
  std::exit(1);
}

// How many numbers of `ours` nlohmann's dump writes differently (the texts tokenised alike).
int NumbersChanged(const std::string& ours, const std::string& theirs) {
  auto numbers = [](const std::string& text) {
    std::vector<std::string> out;
    for (size_t at = 0; at < text.size();) {
      if (text[at] == '"') {  // skip strings
        for (++at; at < text.size() && text[at] != '"'; ++at) at += text[at] == '\\';
        ++at;
      } else if (text[at] == '-' || (text[at] >= '0' && text[at] <= '9')) {
        const size_t end = text.find_first_of(",]} \n", at);
        out.push_back(text.substr(at, end - at));
        at = end;
      } else {
        ++at;
      }
    }
    return out;
  };
  const std::vector<std::string> a = numbers(ours), b = numbers(theirs);
  int changed = static_cast<int>(std::max(a.size(), b.size()) - std::min(a.size(), b.size()));
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) changed += a[i] != b[i];
  return changed;
}

struct JsonFigures {
  double parse_us, dump_us;
};

JsonFigures BenchJson(const char* name, const std::string& text, int indent) {
  auto parsed = cadp::Json::Parse(text);
  if (!parsed.ok()) Fail(std::string(parsed.status().message()));
  const nlohmann::ordered_json direct = nlohmann::ordered_json::parse(text);
  const double parse_us =
      MicrosPerCall([&] { sink += cadp::Json::Parse(text)->type() != cadp::Json::Type::kNull; });
  const double dump_us = MicrosPerCall([&] { sink += parsed->Dump(indent).size(); });
  const double nl_parse_us =
      MicrosPerCall([&] { sink += nlohmann::ordered_json::parse(text).size(); });
  const double nl_dump_us = MicrosPerCall([&] { sink += direct.dump(indent).size(); });
  const std::string ours = parsed->Dump(indent), theirs = direct.dump(indent);
  std::printf(
      "json=%s bytes=%zu parse_us=%.2f dump_us=%.2f nlohmann_parse_us=%.2f nlohmann_dump_us=%.2f "
      "same_text=%d numbers_changed=%d\n",
      name, text.size(), parse_us, dump_us, nl_parse_us, nl_dump_us, ours == theirs,
      NumbersChanged(ours, theirs));
  std::fflush(stdout);
  return {parse_us, dump_us};
}

// A policy file shaped like a CADP agent's export for combat/5m_vs_6m (obs 55 + 12 actions + 5
// agent ids in, `hidden` GRU units, attention embed 64), values arbitrary.
std::vector<cadp::NpyArray> Policy(int64_t hidden) {
  const int64_t in = 55 + 12 + 5, actions = 12, embed = 64;
  const std::vector<std::pair<const char*, std::vector<int64_t>>> shapes = {
      {"fc1.weight", {hidden, in}},
      {"fc1.bias", {hidden}},
      {"rnn.weight_ih", {3 * hidden, hidden}},
      {"rnn.weight_hh", {3 * hidden, hidden}},
      {"rnn.bias_ih", {3 * hidden}},
      {"rnn.bias_hh", {3 * hidden}},
      {"att.tovalues.weight", {embed, hidden}},
      {"att.unifyheads.weight", {hidden, embed}},
      {"att.unifyheads.bias", {hidden}},
      {"fc2.weight", {actions, 2 * hidden}},
      {"fc2.bias", {actions}},
      {"t_env", {1}}};
  std::vector<cadp::NpyArray> arrays;
  for (const auto& [name, shape] : shapes) {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    std::vector<float> values(static_cast<size_t>(n));
    for (size_t k = 0; k < values.size(); ++k)
      values[k] = static_cast<float>(k % 97) / 97.0f - 0.5f;
    arrays.push_back(cadp::NpyArray::Float(name, shape, std::move(values)));
  }
  const std::string layout = R"({"nAgents":5,"nActions":12,"obsSize":55,"agentKind":"cadp"})";
  arrays.push_back(cadp::NpyArray::Bytes("__layout__", {layout.begin(), layout.end()}));
  return arrays;
}

struct NpzFigures {
  double write_us, read_us;
};

NpzFigures BenchNpz(int64_t hidden) {
  const std::vector<cadp::NpyArray> arrays = Policy(hidden);
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("bench_file_formats_" + std::to_string(::getpid()) + ".npz"))
                               .string();
  const double write_us = MicrosPerCall([&] {
    if (absl::Status st = cadp::WriteNpz(path, arrays); !st.ok()) Fail(std::string(st.message()));
  });
  const double read_us = MicrosPerCall([&] {
    auto back = cadp::ReadNpz(path);
    if (!back.ok()) Fail(std::string(back.status().message()));
    sink += back->size();
  });
  const auto bytes = std::filesystem::file_size(path);
  std::filesystem::remove(path);
  std::printf("npz=hidden%lld bytes=%llu arrays=%zu write_us=%.1f read_us=%.1f\n",
              static_cast<long long>(hidden), static_cast<unsigned long long>(bytes), arrays.size(),
              write_us, read_us);
  std::fflush(stdout);
  return {write_us, read_us};
}

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--seconds") == 0 && i + 1 < argc) {
      seconds_per_round = std::atof(argv[++i]);
    } else {
      Fail(std::string("usage: bench_file_formats [--seconds S]; unknown ") + argv[i]);
    }
  }
  // Megabyte buffers from the heap, not from mmap: glibc's moving mmap threshold otherwise makes
  // a read of the 1.8 MB file take 0.8 or 4 ms depending on what the process freed before.
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  std::string large = "[";
  for (int k = 0; k < 200; ++k) large += (k > 0 ? "," : "") + std::string(kConfig);
  large += "]";
  const JsonFigures record = BenchJson("metrics_record", kMetricsRecord, 0);
  BenchJson("config", kConfig, 2);
  BenchJson("config_x200", large, 2);
  const NpzFigures policy = BenchNpz(64);
  BenchNpz(256);
  std::printf("json_parse_us=%.2f json_dump_us=%.2f npz_write_us=%.1f npz_read_us=%.1f\n",
              record.parse_us, record.dump_us, policy.write_us, policy.read_us);
  return 0;
}
