// Fuzzes the JSON parser (core/util/json.h) and the run-config reader and validator
// (core/runtime/run_config.h): what `cadp-train --config` and a run dir's config.json feed in.
// Input: JSON text.
// Properties: Parse answers OK or INVALID_ARGUMENT, and the writer and the parser agree (what
// was parsed dumps, parses back and dumps the same); a config answers OK or INVALID_ARGUMENT to
// reading and to validation; a config read from JSON writes out JSON that reads back to the same
// config (the round trip config.json makes at every restart).
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/runtime/run_config.h"
#include "core/util/json.h"
#include "fuzz/check.h"

namespace {

bool InvalidArgument(const absl::Status& s) {
  return s.code() == absl::StatusCode::kInvalidArgument;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  auto json = cadp::Json::Parse(text);
  FUZZ_CHECK(json.ok() || InvalidArgument(json.status()), "%s", json.status().ToString().c_str());
  if (!json.ok()) return 0;
  const std::string dump = json->Dump();
  auto again = cadp::Json::Parse(dump);
  FUZZ_CHECK(again.ok(), "its own dump does not parse: %s", again.status().ToString().c_str());
  FUZZ_CHECK(again->Dump() == dump, "dump changed: %s -> %s", dump.c_str(), again->Dump().c_str());

  cadp::RunConfig config;
  const absl::Status read = cadp::ApplyRunConfigJson(&config, *json);
  FUZZ_CHECK(read.ok() || InvalidArgument(read), "%s", read.ToString().c_str());
  if (!read.ok()) return 0;
  const absl::Status valid = cadp::ValidateRunConfig(config);
  FUZZ_CHECK(valid.ok() || InvalidArgument(valid) || valid.code() == absl::StatusCode::kNotFound,
             "%s", valid.ToString().c_str());

  const std::string written = cadp::RunConfigToJson(config).Dump();
  auto written_json = cadp::Json::Parse(written);
  FUZZ_CHECK(written_json.ok(), "%s", written_json.status().ToString().c_str());
  cadp::RunConfig back;
  const absl::Status reread = cadp::ApplyRunConfigJson(&back, *written_json);
  FUZZ_CHECK(reread.ok(), "the written config does not read back: %s (%s)",
             reread.ToString().c_str(), written.c_str());
  const std::string rewritten = cadp::RunConfigToJson(back).Dump();
  FUZZ_CHECK(rewritten == written, "config changed on the round trip:\n%s\n%s", written.c_str(),
             rewritten.c_str());
  return 0;
}
