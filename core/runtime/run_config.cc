#include "core/runtime/run_config.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <tuple>

#include "absl/algorithm/container.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "core/algorithms/algorithm.h"
#include "core/mixers/registry.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

// One enum field's values: proto name suffix (after the prefix) <-> value.
template <typename E>
struct EnumNames {
  const char* prefix;  // e.g. "AGENT_KIND_"
  std::vector<std::pair<const char*, E>> values;

  absl::StatusOr<E> Parse(absl::string_view path, absl::string_view text) const {
    std::string upper = absl::AsciiStrToUpper(text);
    if (absl::StartsWith(upper, prefix)) upper = upper.substr(std::string(prefix).size());
    for (const auto& [name, value] : values) {
      if (upper == name) return value;
    }
    std::vector<std::string> accepted;
    for (const auto& [name, value] : values) accepted.push_back(absl::StrCat(prefix, name));
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": '", text, "' is not one of ", absl::StrJoin(accepted, ", ")));
  }
  std::string Name(E e) const {
    for (const auto& [name, value] : values) {
      if (value == e) return absl::StrCat(prefix, name);
    }
    return absl::StrCat(prefix, "UNSPECIFIED");
  }
};

const EnumNames<AgentKind> kAgentKinds{"AGENT_KIND_",
                                       {{"RNN", AgentKind::kRnn}, {"CADP", AgentKind::kCadp}}};
const EnumNames<AgentArchitecture> kAgentArchitectures{
    "AGENT_ARCHITECTURE_",
    {{"PYMARL", AgentArchitecture::kPymarl}, {"MAPPO", AgentArchitecture::kMappo}}};
const EnumNames<AdvicePath> kAdvicePaths{
    "ADVICE_PATH_", {{"HEAD", AdvicePath::kHead}, {"RECURRENT", AdvicePath::kRecurrent}}};
const EnumNames<OptimizerKind> kOptimizers{
    "OPTIMIZER_", {{"ADAM", OptimizerKind::kAdam}, {"RMSPROP", OptimizerKind::kRmsProp}}};
const EnumNames<WqmixWeighting> kWqmixWeightings{
    "WQMIX_WEIGHTING_",
    {{"OPTIMISTIC", WqmixWeighting::kOptimistic}, {"CENTRAL", WqmixWeighting::kCentral}}};
const EnumNames<QtranNetworkSize> kQtranNetworkSizes{
    "QTRAN_NETWORK_SIZE_", {{"SMALL", QtranNetworkSize::kSmall}, {"BIG", QtranNetworkSize::kBig}}};
const EnumNames<PruningNormalization> kNormalizations{
    "PRUNING_NORMALIZATION_",
    {{"MEAN_ENTRIES", PruningNormalization::kMeanEntries},
     {"SUM_AGENTS", PruningNormalization::kSumAgents}}};

std::string KnownMixerNames() {
  std::vector<std::string> names;
  for (const MixerType* t : MixerTypes()) names.push_back(t->name);
  return absl::StrJoin(names, ", ");
}

// Old names (before the mixer registry) are accepted with one warning per name per process, so
// config.json files and clients of that time keep working.
void WarnLegacyPath(absl::string_view path, absl::string_view now) {
  static absl::Mutex mu(absl::kConstInit);
  static auto* warned = new std::set<std::string>();
  absl::MutexLock lock(&mu);
  if (warned->insert(std::string(path)).second) {
    CADP_LOG(WARNING) << "config field " << path << " is an old name; use " << now;
  }
}

// mixer.kind (MIXER_KIND_QPLEX, qplex) and the flat mixer fields of the code before the registry
// (mixer.embed_dim, mixer.qplex_num_kernel, ...). NOT_FOUND when `field` is not one of them.
absl::Status SetLegacyMixerField(RunConfig* config, absl::string_view field,
                                 absl::string_view value) {
  if (field == "kind") {
    const std::string lower = absl::AsciiStrToLower(value);
    absl::string_view name_view = lower;
    absl::ConsumePrefix(&name_view, "mixer_kind_");
    const std::string name(name_view);
    WarnLegacyPath("mixer.kind", "mixer.name");
    if (FindMixerType(name) == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(
          "mixer.kind: '", value, "' is not a registered mixer (", KnownMixerNames(), ")"));
    }
    config->mixer.name = name;
    return absl::OkStatus();
  }
  const auto targets = LegacyMixerFieldTargets(field);
  if (targets.empty()) return absl::NotFoundError("not an old mixer field");
  std::vector<std::string> now;
  for (const auto& [mixer, name] : targets) {
    RETURN_IF_ERROR(SetMixerField(&config->mixer, mixer, name, value));
    now.push_back(absl::StrCat("mixer.", mixer, ".", name));
  }
  WarnLegacyPath(absl::StrCat("mixer.", field), absl::StrJoin(now, " / "));
  return absl::OkStatus();
}

Json MixerValueJson(const MixerFieldSpec& spec, const MixerValue& v) {
  if (const auto* i = std::get_if<int64_t>(&v)) return Json(*i);
  if (const auto* d = std::get_if<double>(&v)) return Json(*d);
  if (const auto* b = std::get_if<bool>(&v)) return Json(*b);
  return Json(MixerValueText(spec, v));
}

// A field: its path, how to write it as JSON, and how to set it from text.
struct Field {
  std::string path;
  std::function<Json(const RunConfig&)> get;
  std::function<absl::Status(RunConfig&, absl::string_view)> set;
  // Whether RunConfigToJson writes it (an algorithm's own section only for that algorithm, as a
  // mixer's fields only for that mixer); empty: always.
  std::function<bool(const RunConfig&)> written = {};
};

// The fields of one algorithm's section (learner.<section>.*), written for that algorithm only.
std::vector<Field> ForAlgorithm(const char* algorithm, std::vector<Field> fields) {
  for (Field& f : fields) {
    f.written = [algorithm](const RunConfig& c) { return c.learner.name == algorithm; };
  }
  return fields;
}

absl::Status Expected(absl::string_view path, absl::string_view value, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(path, ": '", value, "' is not ", what));
}

template <typename Member>
Field IntField(std::string path, Member member) {
  return {path, [member](const RunConfig& c) { return Json(static_cast<int64_t>(member(c))); },
          [path, member](RunConfig& c, absl::string_view v) -> absl::Status {
            int64_t x;
            if (!ParseJsonInteger(v, &x)) return Expected(path, v, "an integer");
            member(c) = static_cast<std::remove_reference_t<decltype(member(c))>>(x);
            return absl::OkStatus();
          }};
}

template <typename Member>
Field DoubleField(std::string path, Member member) {
  return {path, [member](const RunConfig& c) { return Json(static_cast<double>(member(c))); },
          [path, member](RunConfig& c, absl::string_view v) -> absl::Status {
            double x;
            if (!absl::SimpleAtod(v, &x) || !std::isfinite(x)) {
              return Expected(path, v, "a finite number");
            }
            member(c) = x;
            return absl::OkStatus();
          }};
}

template <typename Member>
Field BoolField(std::string path, Member member) {
  return {path, [member](const RunConfig& c) { return Json(static_cast<bool>(member(c))); },
          [path, member](RunConfig& c, absl::string_view v) -> absl::Status {
            const std::string s = absl::AsciiStrToLower(v);
            if (s == "true" || s == "1") {
              member(c) = true;
            } else if (s == "false" || s == "0") {
              member(c) = false;
            } else {
              return Expected(path, v, "true or false");
            }
            return absl::OkStatus();
          }};
}

template <typename E, typename Member>
Field EnumField(std::string path, const EnumNames<E>& names, Member member) {
  return {path, [&names, member](const RunConfig& c) { return Json(names.Name(member(c))); },
          [path, &names, member](RunConfig& c, absl::string_view v) -> absl::Status {
            ASSIGN_OR_RETURN(member(c), names.Parse(path, v));
            return absl::OkStatus();
          }};
}

// A name a registry must know (mixer.name, learner.name): INVALID_ARGUMENT lists the known ones.
template <typename Member>
Field RegisteredNameField(std::string path, std::string what, Member member,
                          bool (*known)(absl::string_view), std::string (*known_names)()) {
  return {path, [member](const RunConfig& c) { return Json(member(c)); },
          [path, what, member, known, known_names](RunConfig& c,
                                                   absl::string_view v) -> absl::Status {
            if (!known(v)) {
              return absl::InvalidArgumentError(absl::StrCat(
                  path, ": '", v, "' is not a registered ", what, " (", known_names(), ")"));
            }
            member(c) = std::string(v);
            return absl::OkStatus();
          }};
}

#define CADP_M(expr) \
  [](auto& c) -> auto& { return c.expr; }

const std::vector<Field>& Fields() {
  static const auto* fields = [] {
    auto* all = new std::vector<Field>{
        {"scenario", [](const RunConfig& c) { return Json(c.scenario); },
         [](RunConfig& c, absl::string_view v) {
           c.scenario = std::string(v);
           return absl::OkStatus();
         }},
        IntField("seed", CADP_M(seed)),
        IntField("t_max", CADP_M(t_max)),
        EnumField("agent.kind", kAgentKinds, CADP_M(agent.kind)),
        IntField("agent.hidden_dim", CADP_M(agent.hidden_dim)),
        IntField("agent.attention_heads", CADP_M(agent.attention_heads)),
        IntField("agent.attention_embed_dim", CADP_M(agent.attention_embed_dim)),
        EnumField("agent.advice_path", kAdvicePaths, CADP_M(agent.advice_path)),
        BoolField("agent.input_last_action", CADP_M(agent.input_last_action)),
        BoolField("agent.input_agent_id", CADP_M(agent.input_agent_id)),
        BoolField("agent.mask_dead_agents", CADP_M(agent.mask_dead_agents)),
        EnumField("agent.architecture", kAgentArchitectures, CADP_M(agent.architecture)),
        BoolField("agent.recurrent", CADP_M(agent.recurrent)),
        DoubleField("agent.head_gain", CADP_M(agent.head_gain)),
        // The mixer's own fields are the registry's (mixer.<mixer>.<field>, SetRunConfigField).
        RegisteredNameField(
            "mixer.name", "mixer", CADP_M(mixer.name),
            [](absl::string_view v) { return FindMixerType(v) != nullptr; }, KnownMixerNames),
        // The algorithm by its registered name (core/algorithms/algorithm.h).
        RegisteredNameField(
            "learner.name", "algorithm", CADP_M(learner.name),
            [](absl::string_view v) { return FindAlgorithmType(v) != nullptr; },
            KnownAlgorithmNames),
        EnumField("learner.optimizer", kOptimizers, CADP_M(learner.optimizer)),
        DoubleField("learner.lr", CADP_M(learner.lr)),
        DoubleField("learner.gamma", CADP_M(learner.gamma)),
        IntField("learner.batch_size", CADP_M(learner.batch_size)),
        IntField("learner.buffer_size", CADP_M(learner.buffer_size)),
        IntField("learner.target_update_interval_episodes",
                 CADP_M(learner.target_update_interval_episodes)),
        DoubleField("learner.grad_norm_clip", CADP_M(learner.grad_norm_clip)),
        BoolField("learner.double_q", CADP_M(learner.double_q)),
        DoubleField("learner.td_lambda", CADP_M(learner.td_lambda)),
        DoubleField("learner.optim_alpha", CADP_M(learner.optim_alpha)),
        DoubleField("learner.optim_eps", CADP_M(learner.optim_eps)),
        IntField("learner.threads", CADP_M(learner.threads)),
        DoubleField("exploration.epsilon_start", CADP_M(exploration.epsilon_start)),
        DoubleField("exploration.epsilon_finish", CADP_M(exploration.epsilon_finish)),
        IntField("exploration.epsilon_anneal_t_env", CADP_M(exploration.epsilon_anneal_t_env)),
        DoubleField("pruning.alpha", CADP_M(pruning.alpha)),
        IntField("pruning.start_t_env", CADP_M(pruning.start_t_env)),
        EnumField("pruning.normalization", kNormalizations, CADP_M(pruning.normalization)),
        IntField("evaluation.test_interval", CADP_M(evaluation.test_interval)),
        IntField("evaluation.test_episodes", CADP_M(evaluation.test_episodes)),
        IntField("runner.parallel_envs", CADP_M(runner.parallel_envs)),
        IntField("checkpoint.interval_t_env", CADP_M(checkpoint.interval_t_env)),
        IntField("checkpoint.keep", CADP_M(checkpoint.keep)),
        BoolField("checkpoint.include_replay", CADP_M(checkpoint.include_replay)),
        IntField("log_interval_t_env", CADP_M(log_interval_t_env)),
    };
    // The algorithms' own sections, after learner.threads (their place in the proto).
    std::vector<Field> own = ForAlgorithm(
        "max_q_learner",
        {
            EnumField("learner.wqmix.weighting", kWqmixWeightings, CADP_M(learner.wqmix.weighting)),
            DoubleField("learner.wqmix.alpha", CADP_M(learner.wqmix.alpha)),
            DoubleField("learner.wqmix.qmix_loss_coef", CADP_M(learner.wqmix.qmix_loss_coef)),
            DoubleField("learner.wqmix.central_loss_coef", CADP_M(learner.wqmix.central_loss_coef)),
            IntField("learner.wqmix.central_embed_dim", CADP_M(learner.wqmix.central_embed_dim)),
            IntField("learner.wqmix.central_hidden_dim", CADP_M(learner.wqmix.central_hidden_dim)),
        });
    for (Field& f : ForAlgorithm(
             "qtran_learner",
             {
                 DoubleField("learner.qtran.lambda_opt", CADP_M(learner.qtran.lambda_opt)),
                 DoubleField("learner.qtran.lambda_nopt", CADP_M(learner.qtran.lambda_nopt)),
                 IntField("learner.qtran.embed_dim", CADP_M(learner.qtran.embed_dim)),
                 EnumField("learner.qtran.network_size", kQtranNetworkSizes,
                           CADP_M(learner.qtran.network_size)),
             })) {
      own.push_back(std::move(f));
    }
    for (Field& f : ForAlgorithm(
             "mappo",
             {
                 IntField("learner.ppo.rollout_length", CADP_M(learner.ppo.rollout_length)),
                 IntField("learner.ppo.epochs", CADP_M(learner.ppo.epochs)),
                 IntField("learner.ppo.num_mini_batch", CADP_M(learner.ppo.num_mini_batch)),
                 DoubleField("learner.ppo.clip", CADP_M(learner.ppo.clip)),
                 DoubleField("learner.ppo.entropy_coef", CADP_M(learner.ppo.entropy_coef)),
                 DoubleField("learner.ppo.value_loss_coef", CADP_M(learner.ppo.value_loss_coef)),
                 DoubleField("learner.ppo.huber_delta", CADP_M(learner.ppo.huber_delta)),
                 DoubleField("learner.ppo.critic_lr", CADP_M(learner.ppo.critic_lr)),
                 DoubleField("learner.ppo.adam_eps", CADP_M(learner.ppo.adam_eps)),
                 DoubleField("learner.ppo.gae_lambda", CADP_M(learner.ppo.gae_lambda)),
                 IntField("learner.ppo.chunk_length", CADP_M(learner.ppo.chunk_length)),
                 BoolField("learner.ppo.agent_specific_state",
                           CADP_M(learner.ppo.agent_specific_state)),
                 BoolField("learner.ppo.death_mask", CADP_M(learner.ppo.death_mask)),
                 BoolField("learner.ppo.value_active_masks", CADP_M(learner.ppo.value_active_masks)),
                 BoolField("learner.ppo.policy_active_masks",
                           CADP_M(learner.ppo.policy_active_masks)),
             })) {
      own.push_back(std::move(f));
    }
    auto at = std::find_if(all->begin(), all->end(),
                           [](const Field& f) { return f.path == "learner.threads"; });
    all->insert(at + 1, own.begin(), own.end());
    return all;
  }();
  return *fields;
}

#undef CADP_M

std::string JsonLeafText(const Json& v) {
  switch (v.type()) {
    case Json::Type::kString:
      return v.string();
    case Json::Type::kBool:
      return v.boolean() ? "true" : "false";
    default:
      return v.Dump();
  }
}

absl::Status ApplyJsonAt(RunConfig* config, const Json& json, const std::string& prefix) {
  for (const auto& [key, value] : json.members()) {
    const std::string path = prefix.empty() ? key : absl::StrCat(prefix, ".", key);
    if (path == "env_options") {
      if (!value.is_object()) {
        return absl::InvalidArgumentError("env_options must be an object of strings");
      }
      for (const auto& [k, v] : value.members()) config->env_options[k] = JsonLeafText(v);
      continue;
    }
    if (value.is_object()) {
      RETURN_IF_ERROR(ApplyJsonAt(config, value, path));
    } else if (value.type() == Json::Type::kArray) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": arrays are not config values"));
    } else if (!value.is_null()) {
      RETURN_IF_ERROR(SetRunConfigField(config, path, JsonLeafText(value)));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status SetRunConfigField(RunConfig* config, absl::string_view path, absl::string_view value) {
  if (absl::StartsWith(path, "env_options.")) {
    const absl::string_view key = path.substr(std::string("env_options.").size());
    if (key.empty()) return absl::InvalidArgumentError("env_options.<name> needs a name");
    config->env_options[std::string(key)] = std::string(value);
    return absl::OkStatus();
  }
  for (const Field& f : Fields()) {
    if (f.path == path) return f.set(*config, value);
  }
  if (absl::StartsWith(path, "mixer.")) {
    const absl::string_view rest = path.substr(std::string("mixer.").size());
    const size_t dot = rest.find('.');
    if (dot != absl::string_view::npos) {
      return SetMixerField(&config->mixer, rest.substr(0, dot), rest.substr(dot + 1), value);
    }
    const absl::Status legacy = SetLegacyMixerField(config, rest, value);
    if (!absl::IsNotFound(legacy)) return legacy;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown config field '", path, "'; known: ", absl::StrJoin(RunConfigFieldPaths(), ", "),
      ", env_options.<name>"));
}

absl::Status ApplyRunConfigOverride(RunConfig* config, absl::string_view assignment) {
  const size_t eq = assignment.find('=');
  if (eq == absl::string_view::npos || eq == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("override '", assignment, "' is not PATH=VALUE (e.g. pruning.alpha=0.5)"));
  }
  return SetRunConfigField(config, assignment.substr(0, eq), assignment.substr(eq + 1));
}

absl::Status ApplyRunConfigJson(RunConfig* config, const Json& json) {
  if (!json.is_object()) return absl::InvalidArgumentError("a run config must be a JSON object");
  return ApplyJsonAt(config, json, "");
}

namespace {

// Sets the leaf at a dotted path below `node`, making the objects on the way ("learner.wqmix.alpha"
// -> {"learner": {"wqmix": {"alpha": ...}}}), in the order fields come.
void SetAtPath(Json* node, absl::string_view path, Json value) {
  const size_t dot = path.find('.');
  if (dot == absl::string_view::npos) {
    node->Set(std::string(path), std::move(value));
    return;
  }
  const std::string key(path.substr(0, dot));
  Json child = (*node)[key].is_object() ? (*node)[key] : Json::Object();
  SetAtPath(&child, path.substr(dot + 1), std::move(value));
  node->Set(key, std::move(child));
}

}  // namespace

Json RunConfigToJson(const RunConfig& config) {
  Json out = Json::Object();
  for (const Field& f : Fields()) {
    if (f.written && !f.written(config)) continue;
    SetAtPath(&out, f.path, f.get(config));
    if (f.path == "scenario") {
      Json options = Json::Object();
      for (const auto& [k, v] : config.env_options) options.Set(k, v);
      out.Set("env_options", options);
    }
    if (f.path == "mixer.name") {
      // The chosen mixer's fields, resolved over its defaults: {"name": "qplex", "qplex": {...}}.
      // A config that does not resolve (an unknown name) writes its name alone; validation says
      // what is wrong.
      const MixerType* type = FindMixerType(config.mixer.name);
      auto params = ResolveMixerParams(config.mixer);
      if (type != nullptr && params.ok() && !type->fields.empty()) {
        Json fields = Json::Object();
        for (size_t k = 0; k < type->fields.size(); ++k) {
          fields.Set(type->fields[k].name,
                     MixerValueJson(type->fields[k], params->values()[k].second));
        }
        SetAtPath(&out, absl::StrCat("mixer.", config.mixer.name), fields);
      }
    }
  }
  return out;
}

std::vector<std::string> RunConfigFieldPaths() {
  std::vector<std::string> out;
  for (const Field& f : Fields()) {
    out.push_back(f.path);
    if (f.path != "mixer.name") continue;
    for (const MixerType* type : MixerTypes()) {
      for (const MixerFieldSpec& field : type->fields) {
        out.push_back(absl::StrCat("mixer.", type->name, ".", field.name));
      }
    }
  }
  return out;
}

std::vector<RescaledField> ResolveScheduleForTMax(const RunConfig& preset,
                                                  const std::set<std::string>& set_paths,
                                                  RunConfig* config) {
  std::vector<RescaledField> out;
  if (preset.t_max <= 0 || config->t_max >= preset.t_max) return out;
  // The ratio in long double: 4.05M * 3M would not overflow int64, but the product of two
  // caller-chosen values might.
  const long double ratio =
      static_cast<long double>(config->t_max) / static_cast<long double>(preset.t_max);
  const std::pair<const char*, std::pair<int64_t, int64_t*>> fields[] = {
      {"pruning.start_t_env", {preset.pruning.start_t_env, &config->pruning.start_t_env}},
      {"exploration.epsilon_anneal_t_env",
       {preset.exploration.epsilon_anneal_t_env, &config->exploration.epsilon_anneal_t_env}},
  };
  for (const auto& [path, values] : fields) {
    const auto& [preset_value, value] = values;
    if (set_paths.count(path) > 0) continue;
    const int64_t scaled = std::llround(static_cast<long double>(preset_value) * ratio);
    if (scaled == *value) continue;
    out.push_back({path, preset_value, scaled});
    *value = scaled;
  }
  return out;
}

namespace {
void CollectJsonPaths(const Json& json, const std::string& prefix, std::set<std::string>* out) {
  for (const auto& [key, value] : json.members()) {
    const std::string path = prefix.empty() ? key : absl::StrCat(prefix, ".", key);
    if (value.is_object()) {
      CollectJsonPaths(value, path, out);
    } else if (!value.is_null()) {
      out->insert(path);
    }
  }
}
}  // namespace

std::set<std::string> RunConfigJsonPaths(const Json& json) {
  std::set<std::string> out;
  if (json.is_object()) CollectJsonPaths(json, "", &out);
  return out;
}

std::string DescribeRescaledFields(const std::vector<RescaledField>& fields,
                                   const RunConfig& preset) {
  std::vector<std::string> parts;
  for (const RescaledField& f : fields) {
    parts.push_back(absl::StrCat(f.path, "=", f.value, " (preset ", f.preset_value, " at t_max ",
                                 preset.t_max, ")"));
  }
  return absl::StrJoin(parts, ", ");
}

absl::Status ValidateRunConfig(const RunConfig& c) {
  const auto bad = [](absl::string_view path, absl::string_view rule) {
    return absl::InvalidArgumentError(absl::StrCat(path, " ", rule));
  };
  if (c.scenario.empty()) return bad("scenario", "must name a scenario (e.g. combat/3m)");
  if (c.t_max < 1) return bad("t_max", "must be positive");
  if (c.agent.hidden_dim < 1) return bad("agent.hidden_dim", "must be positive");
  if (c.agent.attention_heads < 1) return bad("agent.attention_heads", "must be positive");
  if (c.agent.attention_embed_dim < 1) return bad("agent.attention_embed_dim", "must be positive");
  RETURN_IF_ERROR(ValidateMixerFields(c.mixer));  // the registered ranges; the environment later
  if (FindAlgorithmType(c.learner.name) == nullptr) {
    return bad("learner.name", absl::StrCat("'", c.learner.name, "' is not a registered algorithm (",
                                            KnownAlgorithmNames(), ")"));
  }
  if (const AlgorithmType* type = FindAlgorithmType(c.learner.name);
      absl::c_find(type->architectures, c.agent.architecture) == type->architectures.end()) {
    return bad("agent.architecture",
               absl::StrCat(kAgentArchitectures.Name(c.agent.architecture),
                            " is not an architecture learner '", c.learner.name, "' trains"));
  }
  if (!c.agent.recurrent && c.agent.architecture != AgentArchitecture::kMappo) {
    return bad("agent.recurrent", "can be false only with AGENT_ARCHITECTURE_MAPPO");
  }
  if (!(c.agent.head_gain > 0 && c.agent.head_gain <= 100)) {
    return bad("agent.head_gain", "must be in (0, 100]");
  }
  if (c.learner.lr <= 0) return bad("learner.lr", "must be positive");
  if (c.learner.gamma < 0 || c.learner.gamma > 1) return bad("learner.gamma", "must be in [0, 1]");
  if (c.learner.batch_size < 1) return bad("learner.batch_size", "must be positive");
  if (c.learner.buffer_size < c.learner.batch_size) {
    return bad("learner.buffer_size", "must be at least learner.batch_size");
  }
  if (c.learner.target_update_interval_episodes < 1) {
    return bad("learner.target_update_interval_episodes", "must be positive");
  }
  if (c.learner.grad_norm_clip <= 0) return bad("learner.grad_norm_clip", "must be positive");
  if (c.learner.threads < 0 || c.learner.threads > 256) {
    return bad("learner.threads", "must be in [0, 256] (0: as many as the learner thread cap)");
  }
  if (c.learner.td_lambda < 0 || c.learner.td_lambda > 1) {
    return bad("learner.td_lambda", "must be in [0, 1]");
  }
  for (auto [path, v] : {std::pair{"exploration.epsilon_start", c.exploration.epsilon_start},
                         std::pair{"exploration.epsilon_finish", c.exploration.epsilon_finish}}) {
    if (v < 0 || v > 1) return bad(path, "must be in [0, 1]");
  }
  if (c.exploration.epsilon_anneal_t_env < 0) {
    return bad("exploration.epsilon_anneal_t_env", "must not be negative");
  }
  if (c.pruning.alpha < 0) return bad("pruning.alpha", "must not be negative");
  if (c.pruning.start_t_env < 0) return bad("pruning.start_t_env", "must not be negative");
  if (c.evaluation.test_interval < 1) return bad("evaluation.test_interval", "must be positive");
  if (c.evaluation.test_episodes < 0)
    return bad("evaluation.test_episodes", "must not be negative");
  if (c.runner.parallel_envs < 1 || c.runner.parallel_envs > 64) {
    return bad("runner.parallel_envs", "must be in [1, 64]");
  }
  if (c.checkpoint.interval_t_env < 0)
    return bad("checkpoint.interval_t_env", "must not be negative");
  if (c.checkpoint.keep < 1) return bad("checkpoint.keep", "must be positive");
  if (c.log_interval_t_env < 1) return bad("log_interval_t_env", "must be positive");
  // Upper bounds, generous against PyMARL's configs (hidden 64, batch 32, buffer 5000), so that a
  // typo gets an error rather than an allocation of terabytes; Run::Create then checks the
  // memory the sizes add up to.
  for (auto [path, v, most] : {std::tuple{"agent.hidden_dim", c.agent.hidden_dim, 4096},
                               std::tuple{"agent.attention_heads", c.agent.attention_heads, 64},
                               std::tuple{"agent.attention_embed_dim", c.agent.attention_embed_dim,
                                          4096},
                               std::tuple{"learner.batch_size", c.learner.batch_size, 4096},
                               std::tuple{"learner.buffer_size", c.learner.buffer_size, 1000000},
                               std::tuple{"learner.wqmix.central_embed_dim",
                                          c.learner.wqmix.central_embed_dim, 4096},
                               std::tuple{"learner.wqmix.central_hidden_dim",
                                          c.learner.wqmix.central_hidden_dim, 4096},
                               std::tuple{"learner.ppo.rollout_length",
                                          c.learner.ppo.rollout_length, 100000},
                               std::tuple{"learner.ppo.epochs", c.learner.ppo.epochs, 1000},
                               std::tuple{"learner.ppo.num_mini_batch",
                                          c.learner.ppo.num_mini_batch, 4096},
                               std::tuple{"learner.ppo.chunk_length", c.learner.ppo.chunk_length,
                                          4096},
                               std::tuple{"learner.qtran.embed_dim", c.learner.qtran.embed_dim,
                                          4096},
                               std::tuple{"evaluation.test_episodes", c.evaluation.test_episodes,
                                          100000}}) {
    if (v > most) return bad(path, absl::StrCat("must be at most ", most, ", got ", v));
  }
  return absl::OkStatus();
}

}  // namespace cadp
