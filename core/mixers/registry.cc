#include "core/mixers/registry.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/json.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

// Function-local: registrations run during static initialization, in any order of files.
std::map<std::string, MixerType>& Registry() {
  static auto* registry = new std::map<std::string, MixerType>();
  return *registry;
}

const MixerFieldSpec* FindField(const MixerType& type, absl::string_view field) {
  for (const MixerFieldSpec& f : type.fields) {
    if (f.name == field) return &f;
  }
  return nullptr;
}

std::string KnownMixers() {
  std::vector<std::string> names;
  for (const auto& [name, type] : Registry()) names.push_back(name);
  return absl::StrJoin(names, ", ");
}

absl::StatusOr<MixerValue> ParseValue(const MixerFieldSpec& f, const std::string& path,
                                      absl::string_view text) {
  const auto expected = [&](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": '", text, "' is not ", what));
  };
  switch (f.type) {
    case MixerFieldSpec::Type::kInt: {
      int64_t x;
      if (!ParseJsonInteger(text, &x)) return expected("an integer");
      return MixerValue(x);
    }
    case MixerFieldSpec::Type::kDouble: {
      double x;
      if (!absl::SimpleAtod(text, &x) || !std::isfinite(x)) return expected("a finite number");
      return MixerValue(x);
    }
    case MixerFieldSpec::Type::kBool: {
      const std::string s = absl::AsciiStrToLower(text);
      if (s == "true" || s == "1") return MixerValue(true);
      if (s == "false" || s == "0") return MixerValue(false);
      return expected("true or false");
    }
    case MixerFieldSpec::Type::kChoice: {
      // The proto's enum names ("QPLEX_WEIGHTS_GENERAL") and the short forms ("general").
      std::string lower = absl::AsciiStrToLower(text);
      const std::string prefix = absl::AsciiStrToLower(f.choice_prefix);
      if (absl::StartsWith(lower, prefix)) lower = lower.substr(prefix.size());
      if (std::find(f.choices.begin(), f.choices.end(), lower) != f.choices.end()) {
        return MixerValue(lower);
      }
      std::vector<std::string> accepted;
      for (const std::string& c : f.choices) {
        accepted.push_back(absl::StrCat(f.choice_prefix, absl::AsciiStrToUpper(c)));
      }
      return expected(absl::StrCat("one of ", absl::StrJoin(accepted, ", ")));
    }
  }
  return expected("a value");
}

absl::Status CheckRange(const MixerFieldSpec& f, const std::string& path, const MixerValue& v) {
  if (f.type != MixerFieldSpec::Type::kInt) return absl::OkStatus();
  const int64_t x = std::get<int64_t>(v);
  if (x < f.min || x > f.max) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, " must be in [", f.min, ", ", f.max, "], got ", x));
  }
  return absl::OkStatus();
}

}  // namespace

namespace {
MixerFieldSpec BaseSpec(std::string name, MixerFieldSpec::Type type, MixerValue default_value,
                        std::string help, std::vector<std::string> legacy) {
  MixerFieldSpec f;
  f.name = std::move(name);
  f.type = type;
  f.default_value = std::move(default_value);
  f.help = std::move(help);
  f.legacy_names = std::move(legacy);
  return f;
}
}  // namespace

MixerFieldSpec MixerFieldSpec::Int(std::string name, int64_t default_value, int64_t min,
                                   int64_t max, std::string help,
                                   std::vector<std::string> legacy) {
  MixerFieldSpec f = BaseSpec(std::move(name), Type::kInt, default_value, std::move(help),
                              std::move(legacy));
  f.min = min;
  f.max = max;
  return f;
}

MixerFieldSpec MixerFieldSpec::Double(std::string name, double default_value, std::string help,
                                      std::vector<std::string> legacy) {
  return BaseSpec(std::move(name), Type::kDouble, default_value, std::move(help),
                  std::move(legacy));
}

MixerFieldSpec MixerFieldSpec::Bool(std::string name, bool default_value, std::string help,
                                    std::vector<std::string> legacy) {
  return BaseSpec(std::move(name), Type::kBool, default_value, std::move(help), std::move(legacy));
}

MixerFieldSpec MixerFieldSpec::Choice(std::string name, std::string prefix,
                                      std::vector<std::string> choices, std::string default_value,
                                      std::string help, std::vector<std::string> legacy) {
  MixerFieldSpec f = BaseSpec(std::move(name), Type::kChoice, std::move(default_value),
                              std::move(help), std::move(legacy));
  f.choice_prefix = std::move(prefix);
  f.choices = std::move(choices);
  return f;
}

const MixerValue& MixerParams::Get(absl::string_view field) const {
  for (const auto& [name, value] : values_) {
    if (name == field) return value;
  }
  CADP_LOG(FATAL) << "mixer " << mixer_ << " reads the undeclared field " << field;
  return values_.front().second;  // not reached
}

int64_t MixerParams::Int(absl::string_view field) const {
  const MixerValue& v = Get(field);
  CADP_CHECK(std::holds_alternative<int64_t>(v)) << mixer_ << "." << field << " is not an integer";
  return std::get<int64_t>(v);
}

double MixerParams::Double(absl::string_view field) const {
  const MixerValue& v = Get(field);
  CADP_CHECK(std::holds_alternative<double>(v)) << mixer_ << "." << field << " is not a number";
  return std::get<double>(v);
}

bool MixerParams::Bool(absl::string_view field) const {
  const MixerValue& v = Get(field);
  CADP_CHECK(std::holds_alternative<bool>(v)) << mixer_ << "." << field << " is not a flag";
  return std::get<bool>(v);
}

const std::string& MixerParams::Choice(absl::string_view field) const {
  const MixerValue& v = Get(field);
  CADP_CHECK(std::holds_alternative<std::string>(v)) << mixer_ << "." << field
                                                     << " is not a choice";
  return std::get<std::string>(v);
}

double SequentialParameterCount(const std::vector<double>& sizes, bool last_bias) {
  double n = 0;
  for (size_t k = 0; k + 1 < sizes.size(); ++k) {
    n += sizes[k] * sizes[k + 1] + (k + 2 < sizes.size() || last_bias ? sizes[k + 1] : 0);
  }
  return n;
}

bool RegisterMixer(MixerType type) {
  const std::string name = type.name;
  CADP_CHECK(!name.empty()) << "a mixer needs a name";
  CADP_CHECK(Registry().count(name) == 0) << "mixer " << name << " registered twice";
  CADP_CHECK((type.make_float == nullptr) == (type.make_double == nullptr))
      << "mixer " << name << ": give both factories or neither";
  Registry().emplace(name, std::move(type));
  return true;
}

const MixerType* FindMixerType(absl::string_view name) {
  auto it = Registry().find(std::string(name));
  return it == Registry().end() ? nullptr : &it->second;
}

std::vector<const MixerType*> MixerTypes() {
  std::vector<const MixerType*> out;
  for (const auto& [name, type] : Registry()) out.push_back(&type);
  return out;
}

absl::StatusOr<MixerParams> ResolveMixerParams(const MixerConfig& config) {
  const MixerType* type = FindMixerType(config.name);
  if (type == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat("mixer.name: '", config.name,
                                                   "' is not a registered mixer (",
                                                   KnownMixers(), ")"));
  }
  const auto set = config.values.find(config.name);
  if (set != config.values.end()) {
    for (const auto& [field, value] : set->second) {
      if (FindField(*type, field) == nullptr) {
        return absl::InvalidArgumentError(absl::StrCat("mixer.", config.name, ".", field,
                                                       ": mixer ", config.name,
                                                       " has no such field"));
      }
    }
  }
  std::vector<std::pair<std::string, MixerValue>> values;
  for (const MixerFieldSpec& f : type->fields) {
    MixerValue v = f.default_value;
    if (set != config.values.end()) {
      if (auto it = set->second.find(f.name); it != set->second.end()) v = it->second;
    }
    // An integer given for a real field (Set("qplex", "attend_reg_coef", 0) in C++) is that real.
    if (f.type == MixerFieldSpec::Type::kDouble && std::holds_alternative<int64_t>(v)) {
      v = static_cast<double>(std::get<int64_t>(v));
    }
    if (v.index() != f.default_value.index()) {
      return absl::InvalidArgumentError(absl::StrCat("mixer.", config.name, ".", f.name,
                                                     ": a value of the wrong type"));
    }
    values.emplace_back(f.name, std::move(v));
  }
  return MixerParams(config.name, std::move(values));
}

absl::Status SetMixerField(MixerConfig* config, absl::string_view mixer, absl::string_view field,
                           absl::string_view text) {
  const std::string path = absl::StrCat("mixer.", mixer, ".", field);
  const MixerType* type = FindMixerType(mixer);
  if (type == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": no mixer '", mixer, "' (",
                                                   KnownMixers(), ")"));
  }
  const MixerFieldSpec* f = FindField(*type, field);
  if (f == nullptr) {
    std::vector<std::string> names;
    for (const MixerFieldSpec& g : type->fields) names.push_back(g.name);
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": mixer ", mixer, " has no field '", field, "' (its fields: ",
                     names.empty() ? "none" : absl::StrJoin(names, ", "), ")"));
  }
  ASSIGN_OR_RETURN(MixerValue v, ParseValue(*f, path, text));
  config->SetValue(std::string(mixer), std::string(field), std::move(v));
  return absl::OkStatus();
}

std::string MixerValueText(const MixerFieldSpec& spec, const MixerValue& value) {
  if (const auto* i = std::get_if<int64_t>(&value)) return absl::StrCat(*i);
  if (const auto* d = std::get_if<double>(&value)) return absl::StrCat(*d);
  if (const auto* b = std::get_if<bool>(&value)) return *b ? "true" : "false";
  return absl::StrCat(spec.choice_prefix, absl::AsciiStrToUpper(std::get<std::string>(value)));
}

std::vector<std::pair<std::string, std::string>> LegacyMixerFieldTargets(absl::string_view name) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& [mixer, type] : Registry()) {
    for (const MixerFieldSpec& f : type.fields) {
      if (std::find(f.legacy_names.begin(), f.legacy_names.end(), name) != f.legacy_names.end()) {
        out.emplace_back(mixer, f.name);
      }
    }
  }
  return out;
}

absl::Status ValidateMixerFields(const MixerConfig& config) {
  ASSIGN_OR_RETURN(const MixerParams params, ResolveMixerParams(config));
  const MixerType& type = *FindMixerType(config.name);
  for (size_t k = 0; k < type.fields.size(); ++k) {
    const MixerFieldSpec& f = type.fields[k];
    RETURN_IF_ERROR(
        CheckRange(f, absl::StrCat("mixer.", config.name, ".", f.name), params.values()[k].second));
  }
  return absl::OkStatus();
}

absl::Status ValidateMixerConfig(const MixerConfig& config, const EnvironmentSpec& spec) {
  RETURN_IF_ERROR(ValidateMixerFields(config));
  ASSIGN_OR_RETURN(const MixerParams params, ResolveMixerParams(config));
  const MixerType& type = *FindMixerType(config.name);
  if (type.validate) RETURN_IF_ERROR(type.validate(params, spec));
  return absl::OkStatus();
}

}  // namespace cadp
