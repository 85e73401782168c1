// MixerConfig: the value-factorisation mixer of a run (RunConfig.mixer): a registered mixer's name
// and the values set for mixers' own fields (core/mixers/registry.h declares each mixer's fields
// and defaults; RunConfig paths are mixer.name and mixer.<mixer>.<field>, e.g.
// mixer.qplex.num_kernel).
//
// A value type. Fields not set take the registered defaults when the mixer is built, so a config
// holds only what a preset or a user chose.
//
// Example:
//   MixerConfig c;
//   c.name = "qplex";
//   c.Set("qplex", "num_kernel", int64_t{10});
#ifndef CADP_CORE_MIXERS_MIXER_CONFIG_H_
#define CADP_CORE_MIXERS_MIXER_CONFIG_H_

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <variant>

namespace cadp {

// One mixer field's value: an integer, a real, a flag, or one of an enumeration's choices (held
// by its short lower-case name, e.g. "general").
using MixerValue = std::variant<int64_t, double, bool, std::string>;

struct MixerConfig {
  std::string name = "qmix";  // a registered mixer: none (IQL), vdn, qmix, qplex, ...
  // Values set, by mixer and field: values["qplex"]["num_kernel"]. Values of mixers other than
  // `name` are kept (a later change of name uses them) but do not affect the run.
  std::map<std::string, std::map<std::string, MixerValue>> values;

  // One overload per value type, so that Set("qplex", "num_kernel", 10) is an integer and
  // Set("qplex", "weights", "general") a choice (a bare variant would find them ambiguous).
  MixerConfig& Set(const std::string& mixer, const std::string& field, int64_t v) {
    return SetValue(mixer, field, v);
  }
  MixerConfig& Set(const std::string& mixer, const std::string& field, int v) {
    return SetValue(mixer, field, int64_t{v});
  }
  MixerConfig& Set(const std::string& mixer, const std::string& field, double v) {
    return SetValue(mixer, field, v);
  }
  MixerConfig& Set(const std::string& mixer, const std::string& field, bool v) {
    return SetValue(mixer, field, v);
  }
  MixerConfig& Set(const std::string& mixer, const std::string& field, const char* v) {
    return SetValue(mixer, field, std::string(v));
  }
  MixerConfig& SetValue(const std::string& mixer, const std::string& field, MixerValue v) {
    values[mixer][field] = std::move(v);
    return *this;
  }
};

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_MIXER_CONFIG_H_
