// Fuzzes checkpoint restore (Run::Restore: the archive, then the algorithm's weights, optimizer,
// replay buffer and the run's counters), what RestoreRun and a server restart read. The fixture
// is a copy of tests/fixtures/runs/qplex_cadp-3m-v1 (a CADP agent with the QPLEX mixer, the
// deepest loader), opened once; each input becomes its checkpoint file. Input: the checkpoint's
// bytes without the trailing checksum, which the target appends so mutations reach the entries
// (fuzz_tensor_archive covers torn files).
// Properties: Restore answers OK, DATA_LOSS, INVALID_ARGUMENT or NOT_FOUND; after any answer the
// run still acts (a test episode), so a failed restore never leaves it half-loaded and broken.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "core/nn/serialize.h"
#include "core/runtime/run.h"
#include "fuzz/check.h"

namespace {

namespace fs = std::filesystem;

constexpr int64_t kStep = 355;  // the fixture's checkpoint

struct Fixture {
  fs::path dir;
  std::unique_ptr<cadp::Run> run;
};

Fixture* Open() {
  auto* f = new Fixture;
  f->dir = fs::temp_directory_path() / ("cadp-fuzz-checkpoint-" + std::to_string(getpid()));
  fs::remove_all(f->dir);
  fs::copy(fs::path(CADP_FIXTURE_RUN), f->dir, fs::copy_options::recursive);
  auto run = cadp::Run::Open("fixture", f->dir.string());
  FUZZ_CHECK(run.ok(), "the fixture run does not open: %s", run.status().ToString().c_str());
  f->run = *std::move(run);
  return f;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Fixture* fixture = Open();
  std::string bytes(reinterpret_cast<const char*>(data), size);
  const uint64_t checksum = cadp::nn::TensorArchive::Checksum(bytes);
  bytes.append(reinterpret_cast<const char*>(&checksum), sizeof(checksum));
  {
    std::ofstream out(fixture->dir / "checkpoints" / (std::to_string(kStep) + ".ckpt"),
                      std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  const absl::Status restored = fixture->run->Restore(kStep);
  const auto code = restored.code();
  FUZZ_CHECK(restored.ok() || code == absl::StatusCode::kDataLoss ||
                 code == absl::StatusCode::kInvalidArgument || code == absl::StatusCode::kNotFound,
             "%s", restored.ToString().c_str());
  auto evaluated = fixture->run->Evaluate({}, 1, false);
  FUZZ_CHECK(evaluated.ok(), "the run no longer acts after restore %s: %s",
             restored.ToString().c_str(), evaluated.status().ToString().c_str());
  return 0;
}
