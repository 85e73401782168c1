// The mixer registry: every mixer (none, vdn, qmix, qplex, ...) registers itself by name from its
// own .cc file, in OpenSpiel's manner, with the fields of its config, their defaults and ranges,
// its checks and its factories. Run configs, presets, validation, the memory estimate and the
// learner reach mixers only through here, so a new mixer is its own files plus one registration
// (docs/architecture.md, "Adding a mixer").
//
// cadp_mixers is linked whole (CMake's WHOLE_ARCHIVE), so registrations in object files that
// nothing else references are kept.
//
// Thread-safety: registration happens during static initialization; lookups afterwards are
// read-only and safe from any thread.
//
// Example (in qmix.cc):
//   CADP_REGISTER_MIXER(qmix, MixerType{
//       .name = "qmix", .description = "...",
//       .fields = {MixerFieldSpec::Int("embed_dim", 32, 1, 4096, "mixing embedding size")},
//       .make_float = MakeMixerOf<QmixMixer, float>,
//       .make_double = MakeMixerOf<QmixMixer, double>});
#ifndef CADP_CORE_MIXERS_REGISTRY_H_
#define CADP_CORE_MIXERS_REGISTRY_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/envs/spec.h"
#include "core/mixers/mixer_config.h"
#include "core/util/rng.h"

namespace cadp {

template <typename T>
class Mixer;

// One field of a mixer's config: RunConfig path mixer.<mixer>.<name>.
struct MixerFieldSpec {
  enum class Type { kInt, kDouble, kBool, kChoice };
  std::string name;
  Type type = Type::kInt;
  MixerValue default_value;
  std::string help;
  int64_t min = 0, max = 0;           // kInt: the accepted range
  std::string choice_prefix;          // kChoice: its proto enum's prefix ("QPLEX_WEIGHTS_")
  std::vector<std::string> choices;   // kChoice: short lower-case names ("qatten", "general")
  // Flat MixerConfig names of the code before the registry ("qplex_num_kernel"): old config.json
  // files and requests keep working, with a warning.
  std::vector<std::string> legacy_names;

  static MixerFieldSpec Int(std::string name, int64_t default_value, int64_t min, int64_t max,
                            std::string help, std::vector<std::string> legacy = {});
  static MixerFieldSpec Double(std::string name, double default_value, std::string help,
                               std::vector<std::string> legacy = {});
  static MixerFieldSpec Bool(std::string name, bool default_value, std::string help,
                             std::vector<std::string> legacy = {});
  static MixerFieldSpec Choice(std::string name, std::string prefix,
                               std::vector<std::string> choices, std::string default_value,
                               std::string help, std::vector<std::string> legacy = {});
};

// A mixer's fields resolved: set values over the registered defaults. Getters CHECK that the
// field exists with that type (a mixer reading a field it did not declare is a bug).
class MixerParams {
 public:
  MixerParams(std::string mixer, std::vector<std::pair<std::string, MixerValue>> values)
      : mixer_(std::move(mixer)), values_(std::move(values)) {}
  int64_t Int(absl::string_view field) const;
  double Double(absl::string_view field) const;
  bool Bool(absl::string_view field) const;
  const std::string& Choice(absl::string_view field) const;
  const std::string& mixer() const { return mixer_; }
  // In declaration order.
  const std::vector<std::pair<std::string, MixerValue>>& values() const { return values_; }

 private:
  const MixerValue& Get(absl::string_view field) const;
  std::string mixer_;
  std::vector<std::pair<std::string, MixerValue>> values_;
};

template <typename T>
using MixerFactory = std::function<std::unique_ptr<Mixer<T>>(const MixerParams&,
                                                             const EnvironmentSpec&, Rng*)>;

struct MixerType {
  // Every member has a default, so a registration names only what it has (no
  // -Wmissing-field-initializers for the rest).
  std::string name = {};  // the RunConfig's mixer.name
  std::string description = {};
  std::vector<MixerFieldSpec> fields = {};
  // Checks beyond the fields' own ranges, against the environment (INVALID_ARGUMENT naming the
  // field as mixer.<name>.<field>); may be empty.
  std::function<absl::Status(const MixerParams&, const EnvironmentSpec&)> validate = {};
  // Both null for "none" (IQL: no mixer, per-agent TD losses).
  MixerFactory<float> make_float = {};
  MixerFactory<double> make_double = {};
  // For EstimateRunMemory, without building the mixer (the estimate guards against sizes too
  // large to build): its parameter count (registry_test checks it against the built mixer's) and
  // the floats of activations per (episode, time step) row of one forward. Empty means 0.
  std::function<double(const MixerParams&, const EnvironmentSpec&)> parameter_count = {};
  std::function<double(const MixerParams&, const EnvironmentSpec&)> activations_per_row = {};
};

// Adds a type; CHECK-fails on a duplicate name. Returns true (for static registration).
bool RegisterMixer(MixerType type);

// nullptr when no mixer has that name.
const MixerType* FindMixerType(absl::string_view name);

// Every registered mixer, by name.
std::vector<const MixerType*> MixerTypes();

// The fields of config.name's mixer resolved over its defaults; INVALID_ARGUMENT for an unknown
// name (listing the known ones).
absl::StatusOr<MixerParams> ResolveMixerParams(const MixerConfig& config);

// Parses `text` for the field mixer.<mixer>.<field> into config (INVALID_ARGUMENT naming the path:
// unknown mixer or field, wrong type, out of range).
absl::Status SetMixerField(MixerConfig* config, absl::string_view mixer, absl::string_view field,
                           absl::string_view text);

// A field's value as text of its JSON form ("10", "true", "QPLEX_WEIGHTS_GENERAL").
std::string MixerValueText(const MixerFieldSpec& spec, const MixerValue& value);

// The registered names (mixer.<mixer>.<field>) an old flat name maps to: "embed_dim" was shared by
// QMIX and QPLEX, so it maps to both; empty when it is not an old name.
std::vector<std::pair<std::string, std::string>> LegacyMixerFieldTargets(absl::string_view name);

// The config names a registered mixer whose set fields exist, have the right types and lie in
// their ranges (INVALID_ARGUMENT naming the field); RunConfig validation, before any environment.
absl::Status ValidateMixerFields(const MixerConfig& config);

// ValidateMixerFields and the mixer's own checks against the environment.
absl::Status ValidateMixerConfig(const MixerConfig& config, const EnvironmentSpec& spec);

// Parameters of a PyTorch nn.Sequential of Linears with biases through `sizes` ({in, ..., out}),
// without the last bias when `last_bias` is false: for parameter_count functions.
double SequentialParameterCount(const std::vector<double>& sizes, bool last_bias = true);

// A factory for mixer classes constructed as M<T>(params, spec, rng).
template <template <typename> class M, typename T>
std::unique_ptr<Mixer<T>> MakeMixerOf(const MixerParams& params, const EnvironmentSpec& spec,
                                      Rng* rng) {
  return std::make_unique<M<T>>(params, spec, rng);
}

#define CADP_REGISTER_MIXER(id, ...)                                                  \
  namespace {                                                                         \
  [[maybe_unused]] const bool kMixerRegistered_##id = ::cadp::RegisterMixer(__VA_ARGS__); \
  }

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_REGISTRY_H_
