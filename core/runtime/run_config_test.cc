#include "core/runtime/run_config.h"

#include <algorithm>

#include "core/runtime/presets.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

TEST(RunConfigTest, OverridesSetFieldsByPath) {
  RunConfig c;
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "agent.hidden_dim=128").ok());
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "mixer.name=vdn").ok());
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "agent.advice_path=ADVICE_PATH_RECURRENT").ok());
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "pruning.alpha=1.5").ok());
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "learner.double_q=false").ok());
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "env_options.sight_range=5").ok());
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "t_max=4e5").ok());
  EXPECT_EQ(c.agent.hidden_dim, 128);
  EXPECT_EQ(c.mixer.name, "vdn");
  EXPECT_EQ(c.agent.advice_path, AdvicePath::kRecurrent);
  EXPECT_EQ(c.pruning.alpha, 1.5);
  EXPECT_FALSE(c.learner.double_q);
  EXPECT_EQ(c.env_options.at("sight_range"), "5");
  EXPECT_EQ(c.t_max, 400000);
}

TEST(RunConfigTest, BadOverridesNameTheField) {
  RunConfig c;
  auto st = ApplyRunConfigOverride(&c, "agent.hiden_dim=3");
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("agent.hiden_dim"), std::string::npos);
  EXPECT_NE(st.message().find("agent.hidden_dim"), std::string::npos);  // lists known ones
  st = ApplyRunConfigOverride(&c, "agent.hidden_dim=big");
  EXPECT_NE(st.message().find("agent.hidden_dim"), std::string::npos);
  st = ApplyRunConfigOverride(&c, "mixer.name=qtran");
  EXPECT_NE(st.message().find("qplex"), std::string::npos) << st;  // lists the registered ones
  st = ApplyRunConfigOverride(&c, "learner.name=ppo");
  EXPECT_NE(st.message().find("learner.name"), std::string::npos) << st;
  EXPECT_NE(st.message().find("q_learner"), std::string::npos) << st;
  EXPECT_TRUE(ApplyRunConfigOverride(&c, "learner.name=q_learner").ok());
  {
    RunConfig unknown;
    unknown.scenario = "combat/3m";
    unknown.learner.name = "ppo";  // set in code, past the override's check
    EXPECT_NE(ValidateRunConfig(unknown).message().find("learner.name"), std::string::npos);
  }
  st = ApplyRunConfigOverride(&c, "mixer.qplex.num_kernels=3");
  EXPECT_NE(st.message().find("num_kernel"), std::string::npos) << st;
  EXPECT_EQ(ApplyRunConfigOverride(&c, "no_equals_sign").code(),
            absl::StatusCode::kInvalidArgument);
  c.scenario = "combat/3m";
  c.learner.gamma = 1.5;
  st = ValidateRunConfig(c);
  EXPECT_NE(st.message().find("learner.gamma"), std::string::npos);
}

TEST(RunConfigTest, TheAgentArchitectureMustSuitTheLearner) {
  RunConfig c;
  c.scenario = "combat/3m";
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "agent.architecture=AGENT_ARCHITECTURE_MAPPO").ok());
  EXPECT_EQ(c.agent.architecture, AgentArchitecture::kMappo);
  absl::Status st = ValidateRunConfig(c);  // q_learner reads Q-values, not a policy's logits
  EXPECT_NE(st.message().find("agent.architecture"), std::string::npos) << st;
  EXPECT_NE(st.message().find("q_learner"), std::string::npos) << st;
  c.agent.architecture = AgentArchitecture::kPymarl;
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "agent.recurrent=false").ok());
  st = ValidateRunConfig(c);
  EXPECT_NE(st.message().find("agent.recurrent"), std::string::npos) << st;
  c.agent.recurrent = true;
  c.agent.head_gain = 0;
  st = ValidateRunConfig(c);
  EXPECT_NE(st.message().find("agent.head_gain"), std::string::npos) << st;
  c.agent.head_gain = 0.01;
  EXPECT_TRUE(ValidateRunConfig(c).ok());
  EXPECT_EQ(RunConfigToJson(c)["agent"]["architecture"].string(), "AGENT_ARCHITECTURE_PYMARL");
}

// Sizes have upper bounds, so a typo is an error rather than an allocation of terabytes (it once
// ended the server with std::bad_alloc).
TEST(RunConfigTest, SizesHaveUpperBounds) {
  for (auto [path, value] : {std::pair{"agent.hidden_dim", "100000"},
                             std::pair{"agent.attention_heads", "65"},
                             std::pair{"mixer.qmix.embed_dim", "5000"},
                             std::pair{"learner.batch_size", "5000"},
                             std::pair{"learner.buffer_size", "2000000000"},
                             std::pair{"learner.wqmix.central_embed_dim", "2000000000"},
                             std::pair{"learner.wqmix.central_hidden_dim", "5000"},
                             std::pair{"learner.qtran.embed_dim", "5000"},
                             std::pair{"evaluation.test_episodes", "1000000"}}) {
    auto c = PresetConfig("qmix_cadp", "combat/3m");
    ASSERT_TRUE(c.ok());
    ASSERT_TRUE(SetRunConfigField(&*c, path, value).ok()) << path;
    if (std::string(path) == "learner.batch_size") c->learner.buffer_size = 10000;
    const absl::Status st = ValidateRunConfig(*c);
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << path;
    EXPECT_NE(st.message().find(path), std::string::npos) << st;
    EXPECT_TRUE(st.message().find("at most") != std::string::npos ||
                st.message().find("must be in [1, 4096]") != std::string::npos)
        << st;
  }
  auto c = PresetConfig("qmix_cadp", "combat/3m");
  ASSERT_TRUE(c.ok());
  c->agent.hidden_dim = 4096;  // the bound itself is allowed
  EXPECT_TRUE(ValidateRunConfig(*c).ok());
}

TEST(RunConfigTest, JsonRoundTripKeepsEveryField) {
  auto c = PresetConfig("qplex_cadp", "combat/corridor");
  ASSERT_TRUE(c.ok());
  c->env_options["sight_range"] = "5";
  c->agent.attention_heads = 2;
  const Json json = RunConfigToJson(*c);
  EXPECT_EQ(json["agent"]["kind"].string(), "AGENT_KIND_CADP");
  EXPECT_EQ(json["mixer"]["name"].string(), "qplex");
  EXPECT_EQ(json["mixer"]["qplex"]["weights"].string(), "QPLEX_WEIGHTS_QATTEN");
  EXPECT_EQ(json["mixer"]["qplex"]["num_kernel"].number(), 4);
  EXPECT_TRUE(json["mixer"]["qmix"].is_null());  // only the chosen mixer's fields
  RunConfig back;
  ASSERT_TRUE(ApplyRunConfigJson(&back, *Json::Parse(json.Dump())).ok());
  EXPECT_EQ(RunConfigToJson(back).Dump(), json.Dump());
  // Proto JSON writes 64-bit integers as strings; they parse too.
  RunConfig s;
  ASSERT_TRUE(ApplyRunConfigJson(&s, *Json::Parse(R"({"t_max": "1234", "seed": "7"})")).ok());
  EXPECT_EQ(s.t_max, 1234);
  EXPECT_EQ(s.seed, 7u);
}

// Config files and requests written before the mixer registry keep working: mixer.kind and the
// flat mixer fields map onto mixer.name and mixer.<mixer>.<field>.
TEST(RunConfigTest, OldFlatMixerFieldsStillApply) {
  RunConfig c;
  const char* old = R"({"mixer": {"kind": "MIXER_KIND_QPLEX", "embed_dim": 4, "hypernet_layers": 2,
                        "qplex_weights": "QPLEX_WEIGHTS_GENERAL", "qplex_num_kernel": 2,
                        "qplex_state_bias": false, "qplex_attend_reg_coef": 0.01}})";
  ASSERT_TRUE(ApplyRunConfigJson(&c, *Json::Parse(old)).ok());
  EXPECT_EQ(c.mixer.name, "qplex");
  const Json json = RunConfigToJson(c);
  EXPECT_EQ(json["mixer"]["qplex"]["embed_dim"].number(), 4);
  EXPECT_EQ(json["mixer"]["qplex"]["num_kernel"].number(), 2);
  EXPECT_EQ(json["mixer"]["qplex"]["weights"].string(), "QPLEX_WEIGHTS_GENERAL");
  EXPECT_FALSE(json["mixer"]["qplex"]["state_bias"].boolean());
  EXPECT_EQ(json["mixer"]["qplex"]["attend_reg_coef"].number(), 0.01);
  c.mixer.name = "qmix";  // embed_dim was shared: it reached QMIX too
  EXPECT_EQ(RunConfigToJson(c)["mixer"]["qmix"]["embed_dim"].number(), 4);
  EXPECT_EQ(RunConfigToJson(c)["mixer"]["qmix"]["hypernet_layers"].number(), 2);
  EXPECT_TRUE(ApplyRunConfigOverride(&c, "mixer.kind=vdn").ok());
  EXPECT_EQ(c.mixer.name, "vdn");
  EXPECT_EQ(ApplyRunConfigOverride(&c, "mixer.qplex_num_kernels=3").code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(PresetsTest, PaperValuesPerScenario) {
  EXPECT_EQ(PresetConfig("qmix_cadp", "combat/5m_vs_6m")->pruning.alpha, 1.0);
  EXPECT_EQ(PresetConfig("qmix_cadp", "combat/corridor")->pruning.alpha, 0.5);
  EXPECT_EQ(PresetConfig("qmix_cadp", "combat/3s5z_vs_3s6z")->exploration.epsilon_anneal_t_env,
            500000);
  EXPECT_EQ(PresetConfig("qmix", "combat/corridor")->exploration.epsilon_anneal_t_env, 500000);
  const auto three_m = PresetConfig("qmix_cadp", "combat/3m");
  EXPECT_EQ(three_m->t_max, 400000);
  EXPECT_EQ(three_m->pruning.start_t_env, 150000);
  EXPECT_EQ(three_m->pruning.alpha, 1.0);
  const auto grf = PresetConfig("qmix_cadp", "football/academy_3_vs_1_with_keeper");
  EXPECT_EQ(grf->learner.optimizer, OptimizerKind::kRmsProp);
  EXPECT_EQ(grf->pruning.alpha, 50.0);
  EXPECT_EQ(grf->t_max, 5050000);
  EXPECT_EQ(grf->pruning.start_t_env, 3000000);
  const auto counter = PresetConfig("vdn_cadp", "football/academy_counterattack_easy");
  EXPECT_EQ(counter->pruning.alpha, 30.0);
  EXPECT_EQ(counter->t_max, 10050000);
  EXPECT_EQ(counter->pruning.start_t_env, 6000000);
  EXPECT_EQ(PresetConfig("qmix", "football/academy_counterattack_easy")->learner.optimizer,
            OptimizerKind::kRmsProp);
  EXPECT_EQ(PresetConfig("vdn_cadp", "")->mixer.name, "vdn");
  EXPECT_EQ(PresetConfig("iql", "")->agent.kind, AgentKind::kRnn);
  EXPECT_EQ(PresetConfig("iql", "")->mixer.name, "none");
  EXPECT_EQ(PresetConfig("nope", "").status().code(), absl::StatusCode::kNotFound);
  for (const PresetInfo& p : ListPresets()) {
    auto c = PresetConfig(p.name, "combat/3m");
    ASSERT_TRUE(c.ok());
    EXPECT_TRUE(ValidateRunConfig(*c).ok()) << p.name;
  }
}

// Issue 14: the other value-decomposition baselines with their published configs.
TEST(PresetsTest, WeightedQmixAndQtranPresetsCarryTheirPublishedConfigs) {
  for (const char* name : {"ow_qmix", "cw_qmix"}) {
    const RunConfig c = *PresetConfig(name, "combat/3m");
    EXPECT_EQ(c.learner.name, "max_q_learner") << name;
    EXPECT_EQ(c.agent.kind, AgentKind::kRnn) << name;
    EXPECT_EQ(c.mixer.name, "qmix") << name;
    EXPECT_EQ(c.learner.optimizer, OptimizerKind::kRmsProp) << name;
    EXPECT_EQ(c.learner.lr, 5e-4) << name;
    EXPECT_EQ(c.learner.buffer_size, 5000) << name;
    EXPECT_EQ(c.learner.target_update_interval_episodes, 200) << name;
    EXPECT_EQ(c.exploration.epsilon_anneal_t_env, 50000) << name;
    EXPECT_TRUE(c.learner.double_q) << name;
    const Json json = RunConfigToJson(c);
    EXPECT_EQ(json["mixer"]["qmix"]["hypernet_layers"].number(), 2) << name;
    EXPECT_EQ(json["learner"]["wqmix"]["central_embed_dim"].number(), 256) << name;
    EXPECT_EQ(json["learner"]["wqmix"]["central_hidden_dim"].number(), 64) << name;
    EXPECT_TRUE(json["learner"]["qtran"].is_null()) << name;  // another algorithm's section
  }
  const RunConfig ow = *PresetConfig("ow_qmix", ""), cw = *PresetConfig("cw_qmix", "");
  EXPECT_EQ(ow.learner.wqmix.weighting, WqmixWeighting::kOptimistic);
  EXPECT_EQ(ow.learner.wqmix.alpha, 0.5);
  EXPECT_EQ(cw.learner.wqmix.weighting, WqmixWeighting::kCentral);
  EXPECT_EQ(cw.learner.wqmix.alpha, 0.75);
  EXPECT_EQ(RunConfigToJson(ow)["learner"]["wqmix"]["weighting"].string(),
            "WQMIX_WEIGHTING_OPTIMISTIC");
  const RunConfig q = *PresetConfig("qtran", "combat/corridor");
  EXPECT_EQ(q.learner.name, "qtran_learner");
  EXPECT_EQ(q.mixer.name, "none");
  EXPECT_EQ(q.agent.kind, AgentKind::kRnn);
  EXPECT_EQ(q.learner.optimizer, OptimizerKind::kRmsProp);
  EXPECT_EQ(q.exploration.epsilon_anneal_t_env, 500000);  // the paper's corridor schedule
  const Json json = RunConfigToJson(q);
  EXPECT_EQ(json["learner"]["qtran"]["lambda_opt"].number(), 1.0);
  EXPECT_EQ(json["learner"]["qtran"]["lambda_nopt"].number(), 0.1);
  EXPECT_EQ(json["learner"]["qtran"]["embed_dim"].number(), 64);
  EXPECT_EQ(json["learner"]["qtran"]["network_size"].string(), "QTRAN_NETWORK_SIZE_SMALL");
  EXPECT_TRUE(json["learner"]["wqmix"].is_null());
  // The Q-learner's configs hold neither section (config.json files as before).
  const Json qmix = RunConfigToJson(*PresetConfig("qmix", "combat/3m"));
  EXPECT_TRUE(qmix["learner"]["wqmix"].is_null() && qmix["learner"]["qtran"].is_null());
}

TEST(RunConfigTest, AlgorithmSectionsRoundTripThroughPathsAndJson) {
  RunConfig c = *PresetConfig("cw_qmix", "combat/3m");
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "learner.wqmix.alpha=0.1").ok());
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "learner.wqmix.weighting=optimistic").ok());
  ASSERT_TRUE(ApplyRunConfigOverride(&c, "learner.wqmix.central_embed_dim=32").ok());
  EXPECT_EQ(c.learner.wqmix.alpha, 0.1);
  EXPECT_EQ(c.learner.wqmix.weighting, WqmixWeighting::kOptimistic);
  const absl::Status bad = ApplyRunConfigOverride(&c, "learner.wqmix.weighting=hysteretic");
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("WQMIX_WEIGHTING_CENTRAL"), std::string::npos) << bad;
  RunConfig back;
  ASSERT_TRUE(ApplyRunConfigJson(&back, RunConfigToJson(c)).ok());
  EXPECT_EQ(RunConfigToJson(back).Dump(), RunConfigToJson(c).Dump());
  EXPECT_EQ(back.learner.wqmix.central_embed_dim, 32);
  RunConfig q = *PresetConfig("qtran", "combat/3m");
  ASSERT_TRUE(ApplyRunConfigJson(&q, *Json::Parse(R"({"learner": {"qtran": {
      "lambda_nopt": 1, "network_size": "QTRAN_NETWORK_SIZE_BIG"}}})"))
                  .ok());
  EXPECT_EQ(q.learner.qtran.lambda_nopt, 1.0);
  EXPECT_EQ(q.learner.qtran.network_size, QtranNetworkSize::kBig);
  const std::vector<std::string> paths = RunConfigFieldPaths();
  for (const char* path : {"learner.wqmix.alpha", "learner.qtran.lambda_opt"}) {
    EXPECT_NE(std::find(paths.begin(), paths.end(), path), paths.end()) << path;
  }
}

// Deliverable 5 of issue 10: a shortened run keeps the preset's schedule in proportion.
TEST(RunConfigTest, ShortenedTMaxRescalesPruningStartAndEpsilonAnneal) {
  const RunConfig preset = *PresetConfig("qmix_cadp", "combat/3m");  // t_max 400k, T 150k
  ASSERT_EQ(preset.t_max, 400000);
  ASSERT_EQ(preset.pruning.start_t_env, 150000);
  ASSERT_EQ(preset.exploration.epsilon_anneal_t_env, 50000);
  RunConfig c = preset;
  c.t_max = 40000;
  const std::vector<RescaledField> changed = ResolveScheduleForTMax(preset, {"t_max"}, &c);
  EXPECT_EQ(c.pruning.start_t_env, 15000);
  EXPECT_EQ(c.exploration.epsilon_anneal_t_env, 5000);
  ASSERT_EQ(changed.size(), 2u);
  EXPECT_EQ(changed[0].path, "pruning.start_t_env");
  EXPECT_EQ(changed[0].preset_value, 150000);
  EXPECT_EQ(changed[0].value, 15000);
  EXPECT_EQ(changed[1].path, "exploration.epsilon_anneal_t_env");
  EXPECT_EQ(changed[1].value, 5000);
  EXPECT_EQ(DescribeRescaledFields(changed, preset),
            "pruning.start_t_env=15000 (preset 150000 at t_max 400000), "
            "exploration.epsilon_anneal_t_env=5000 (preset 50000 at t_max 400000)");
  // Rounded to the nearest step, not truncated: 150000 * 7 / 400000 = 2.625.
  RunConfig odd = preset;
  odd.t_max = 7;
  ResolveScheduleForTMax(preset, {}, &odd);
  EXPECT_EQ(odd.pruning.start_t_env, 3);
  // The corridor preset's own budget (4.05M, T 3M, anneal 500k) scales by its own t_max.
  const RunConfig corridor = *PresetConfig("qmix_cadp", "combat/corridor");
  RunConfig short_corridor = corridor;
  short_corridor.t_max = 405000;
  ResolveScheduleForTMax(corridor, {"t_max"}, &short_corridor);
  EXPECT_EQ(short_corridor.pruning.start_t_env, 300000);
  EXPECT_EQ(short_corridor.exploration.epsilon_anneal_t_env, 50000);
}

TEST(RunConfigTest, ExplicitScheduleFieldsAndLongerRunsAreLeftAlone) {
  const RunConfig preset = *PresetConfig("qmix_cadp", "combat/3m");
  // A field the caller set keeps the caller's value, even when it equals the preset's.
  RunConfig c = preset;
  c.t_max = 40000;
  c.pruning.start_t_env = 150000;
  const auto changed = ResolveScheduleForTMax(preset, {"t_max", "pruning.start_t_env"}, &c);
  EXPECT_EQ(c.pruning.start_t_env, 150000);
  EXPECT_EQ(c.exploration.epsilon_anneal_t_env, 5000);
  ASSERT_EQ(changed.size(), 1u);
  EXPECT_EQ(changed[0].path, "exploration.epsilon_anneal_t_env");
  // A longer budget keeps the preset's absolute values.
  RunConfig longer = preset;
  longer.t_max = 800000;
  EXPECT_TRUE(ResolveScheduleForTMax(preset, {"t_max"}, &longer).empty());
  EXPECT_EQ(longer.pruning.start_t_env, 150000);
  EXPECT_EQ(longer.exploration.epsilon_anneal_t_env, 50000);
  // The preset's own t_max changes nothing.
  RunConfig same = preset;
  EXPECT_TRUE(ResolveScheduleForTMax(preset, {"t_max"}, &same).empty());
  EXPECT_EQ(same.pruning.start_t_env, 150000);
}

TEST(RunConfigTest, JsonPathsNameEveryLeaf) {
  const auto paths = RunConfigJsonPaths(*Json::Parse(
      R"({"t_max": 5, "pruning": {"start_t_env": "7", "alpha": 1}, "env_options": {"a": "b"},
          "agent": {}, "seed": null})"));
  EXPECT_EQ(paths, (std::set<std::string>{"t_max", "pruning.start_t_env", "pruning.alpha",
                                          "env_options.a"}));
  // A JSON config that sets pruning.start_t_env protects it from rescaling.
  const RunConfig preset = *PresetConfig("qmix_cadp", "combat/3m");
  RunConfig c = preset;
  const Json partial = *Json::Parse(R"({"t_max": 40000, "pruning": {"start_t_env": 30000}})");
  ASSERT_TRUE(ApplyRunConfigJson(&c, partial).ok());
  ResolveScheduleForTMax(preset, RunConfigJsonPaths(partial), &c);
  EXPECT_EQ(c.pruning.start_t_env, 30000);
  EXPECT_EQ(c.exploration.epsilon_anneal_t_env, 5000);
}

}  // namespace
}  // namespace cadp
