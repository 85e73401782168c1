#include "core/mixers/registry.h"

#include <gtest/gtest.h>

#include "core/mixers/mixer.h"
#include "core/nn/ops.h"

namespace cadp {
namespace {

// A mixer that lives only in this test: Q_tot = scale * sum_i Q_i. It is the whole of what a new
// mixer needs: the class and one registration.
template <typename T>
class ScaledSumMixer : public Mixer<T> {
 public:
  ScaledSumMixer(const MixerParams& p, const EnvironmentSpec&, Rng*)
      : scale_(static_cast<T>(p.Double("scale"))) {}
  MixerOutput<T> Forward(nn::Tape<T>&, const MixerInput<T>& in) override {
    return {nn::Scale(nn::SumCols(in.agent_qs), scale_), {}};
  }
  void AppendParameters(absl::string_view, nn::ParameterList<T>*) override {}

 private:
  T scale_;
};

CADP_REGISTER_MIXER(test_scaled_sum, MixerType{
    .name = "test_scaled_sum",
    .description = "test only: scale * sum_i Q_i",
    .fields = {MixerFieldSpec::Double("scale", 2.0, "the factor")},
    .make_float = MakeMixerOf<ScaledSumMixer, float>,
    .make_double = MakeMixerOf<ScaledSumMixer, double>,
})

EnvironmentSpec Spec() {
  EnvironmentSpec s;
  s.n_agents = 3;
  s.n_actions = 2;
  s.obs_size = 1;
  s.state_size = 6;
  s.unit_dim = 2;
  return s;
}

TEST(MixerRegistryTest, TheBuiltInMixersAndATestOnlyOneAreRegistered) {
  for (const char* name : {"none", "vdn", "qmix", "qplex", "test_scaled_sum"}) {
    EXPECT_NE(FindMixerType(name), nullptr) << name;
  }
  EXPECT_EQ(FindMixerType("qtran"), nullptr);
}

TEST(MixerRegistryTest, ATestOnlyMixerIsBuiltAndConfiguredLikeABuiltInOne) {
  MixerConfig c;
  c.name = "test_scaled_sum";
  ASSERT_TRUE(SetMixerField(&c, "test_scaled_sum", "scale", "0.5").ok());
  Rng rng(1);
  auto m = MakeMixer<double>(c, Spec(), &rng);
  ASSERT_TRUE(m.ok()) << m.status();
  nn::Tape<double> tape;
  nn::MatrixD q(1, 3), s = nn::MatrixD::Zero(1, 6);
  q << 1, 2, 3;
  EXPECT_DOUBLE_EQ((*m)->Forward(tape, {tape.Input(q), tape.Input(s)}).q_tot.value()(0, 0), 3.0);
}

TEST(MixerRegistryTest, UnsetFieldsTakeTheRegisteredDefaults) {
  MixerConfig c;
  c.name = "qplex";
  c.Set("qplex", "num_kernel", 10);
  auto p = ResolveMixerParams(c);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->Int("num_kernel"), 10);
  EXPECT_EQ(p->Int("attention_heads"), 4);
  EXPECT_EQ(p->Choice("weights"), "qatten");
  EXPECT_DOUBLE_EQ(p->Double("attend_reg_coef"), 0.001);
}

TEST(MixerRegistryTest, BadNamesFieldsAndValuesAreNamedInTheError) {
  MixerConfig c;
  c.name = "qtran";
  auto st = ValidateMixerConfig(c, Spec());
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("qplex"), std::string::npos) << st;  // lists the known ones
  st = SetMixerField(&c, "qmix", "num_kernel", "3");
  EXPECT_NE(st.message().find("mixer.qmix.num_kernel"), std::string::npos) << st;
  st = SetMixerField(&c, "qmix", "embed_dim", "many");
  EXPECT_NE(st.message().find("is not an integer"), std::string::npos) << st;
  st = SetMixerField(&c, "qplex", "weights", "fancy");
  EXPECT_NE(st.message().find("QPLEX_WEIGHTS_GENERAL"), std::string::npos) << st;
  c.name = "qmix";
  ASSERT_TRUE(SetMixerField(&c, "qmix", "hypernet_layers", "3").ok());
  st = ValidateMixerConfig(c, Spec());
  EXPECT_NE(st.message().find("mixer.qmix.hypernet_layers must be in [1, 2]"), std::string::npos)
      << st;
  c = MixerConfig();
  c.Set("qmix", "no_such_field", 1);
  EXPECT_EQ(ValidateMixerConfig(c, Spec()).code(), absl::StatusCode::kInvalidArgument);
}

TEST(MixerRegistryTest, ChoicesAcceptProtoNamesAndShortForms) {
  MixerConfig c;
  ASSERT_TRUE(SetMixerField(&c, "qplex", "weights", "QPLEX_WEIGHTS_GENERAL").ok());
  EXPECT_EQ(std::get<std::string>(c.values["qplex"]["weights"]), "general");
  ASSERT_TRUE(SetMixerField(&c, "qplex", "weights", "Qatten").ok());
  EXPECT_EQ(std::get<std::string>(c.values["qplex"]["weights"]), "qatten");
  const MixerFieldSpec& weights = FindMixerType("qplex")->fields[1];
  EXPECT_EQ(MixerValueText(weights, MixerValue(std::string("general"))), "QPLEX_WEIGHTS_GENERAL");
}

TEST(MixerRegistryTest, OldFlatNamesMapOntoTheMixersThatDeclareThem) {
  using Targets = std::vector<std::pair<std::string, std::string>>;
  EXPECT_EQ(LegacyMixerFieldTargets("embed_dim"),
            (Targets{{"qmix", "embed_dim"}, {"qplex", "embed_dim"}}));
  EXPECT_EQ(LegacyMixerFieldTargets("qplex_num_kernel"), (Targets{{"qplex", "num_kernel"}}));
  EXPECT_TRUE(LegacyMixerFieldTargets("scale").empty());
}

// The memory estimate's parameter counts, computed without building the mixer, equal the built
// mixers' counts.
TEST(MixerRegistryTest, DeclaredParameterCountsMatchTheBuiltMixers) {
  std::vector<MixerConfig> configs(7);
  configs[0].name = "qmix";
  configs[1].name = "qmix";
  configs[1].Set("qmix", "hypernet_layers", 2).Set("qmix", "hypernet_embed", 7);
  configs[2].name = "qplex";
  configs[3].name = "qplex";
  configs[3].Set("qplex", "weighted_head", true).Set("qplex", "adv_hypernet_layers", 2);
  configs[4].name = "qplex";
  configs[4]
      .Set("qplex", "weights", "general")
      .Set("qplex", "adv_hypernet_layers", 3)
      .Set("qplex", "num_kernel", 3);
  configs[5].name = "vdn";
  configs[6].name = "test_scaled_sum";
  const EnvironmentSpec spec = Spec();
  for (const MixerConfig& c : configs) {
    Rng rng(1);
    auto m = MakeMixer<float>(c, spec, &rng);
    ASSERT_TRUE(m.ok()) << m.status();
    double built = 0;
    for (const auto& p : (*m)->NamedParameters()) built += p.param->value.size();
    const MixerType& type = *FindMixerType(c.name);
    const double declared =
        type.parameter_count ? type.parameter_count(*ResolveMixerParams(c), spec) : 0;
    EXPECT_EQ(declared, built) << c.name;
  }
}

}  // namespace
}  // namespace cadp
