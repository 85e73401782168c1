// The guides of docs/architecture.md, followed for real: an environment family and a mixer that
// live only in this file (each one class and one registration) train in a Run like the built-in
// ones, through RunConfig paths alone.
#include <filesystem>

#include "core/envs/registry.h"
#include "core/mixers/mixer.h"
#include "core/mixers/registry.h"
#include "core/nn/ops.h"
#include "core/runtime/presets.h"
#include "core/runtime/run.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

// "test/agree": two agents, two actions, five steps; each step pays 1 when both choose action 1
// and the episode is won when they agree every time. Observation and state: the time left.
class AgreeGame : public Environment {
 public:
  explicit AgreeGame(uint64_t seed) : Environment(seed) {
    spec_.n_agents = 2;
    spec_.n_actions = 2;
    spec_.obs_size = 1;
    spec_.state_size = 2;
    spec_.unit_dim = 1;
    spec_.episode_limit = kSteps;
    spec_.obs_feature_names = {"time_left"};
    spec_.state_feature_names = {"time_left_0", "time_left_1"};
    spec_.action_names = {"wait", "agree"};
    spec_.step_info_keys = {"battle_won"};
    spec_.win_key = "battle_won";
  }
  const EnvironmentSpec& spec() const override { return spec_; }
  void WriteObservations(absl::Span<float> out) const override {
    for (float& v : out) v = TimeLeft();
  }
  void WriteState(absl::Span<float> out) const override {
    for (float& v : out) v = TimeLeft();
  }
  void WriteAvailActions(absl::Span<uint8_t> out) const override {
    for (uint8_t& v : out) v = 1;
  }

 protected:
  void DoReset() override { t_ = 0, agreed_ = 0; }
  StepResult DoStep(absl::Span<const int32_t> actions) override {
    StepResult r;
    const bool agree = actions[0] == 1 && actions[1] == 1;
    r.reward = agree ? 1.0f : 0.0f;
    agreed_ += agree ? 1 : 0;
    ++t_;
    r.terminated = t_ == kSteps;
    r.info.values = {r.terminated && agreed_ == kSteps ? 1.0 : 0.0};
    return r;
  }
  bool IsActionAvailable(int, int) const override { return true; }

 private:
  static constexpr int kSteps = 5;
  float TimeLeft() const { return static_cast<float>(kSteps - t_) / kSteps; }
  EnvironmentSpec spec_;
  int t_ = 0, agreed_ = 0;
};

// The environment's one registration.
[[maybe_unused]] const bool kAgreeRegistered = [] {
  RegisterEnvironment(
      ScenarioInfo{"test/agree", "test only: pays when both agents agree", {}},
      [](const EnvironmentOptions&,
         uint64_t seed) -> absl::StatusOr<std::unique_ptr<Environment>> {
        return std::make_unique<AgreeGame>(seed);
      });
  return true;
}();

// A mixer: Q_tot = scale * sum_i Q_i.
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

// The mixer's one registration.
CADP_REGISTER_MIXER(test_scaled_sum, MixerType{
    .name = "test_scaled_sum",
    .description = "test only: scale * sum_i Q_i",
    .fields = {MixerFieldSpec::Double("scale", 1.0, "the factor")},
    .make_float = MakeMixerOf<ScaledSumMixer, float>,
    .make_double = MakeMixerOf<ScaledSumMixer, double>,
})

TEST(ExtensionTest, ATestOnlyEnvironmentAndMixerTrainInARun) {
  auto c = PresetConfig("vdn", "test/agree");
  ASSERT_TRUE(c.ok()) << c.status();
  for (const char* o :
       {"t_max=3000", "mixer.name=test_scaled_sum", "mixer.test_scaled_sum.scale=0.5",
        "learner.batch_size=8", "learner.buffer_size=200",
        "learner.target_update_interval_episodes=20", "learner.threads=1",
        "exploration.epsilon_anneal_t_env=1000", "evaluation.test_interval=1000",
        "evaluation.test_episodes=4", "log_interval_t_env=500", "agent.hidden_dim=16"}) {
    ASSERT_TRUE(ApplyRunConfigOverride(&*c, o).ok()) << o;
  }
  ASSERT_TRUE(ValidateRunConfig(*c).ok());
  const std::string dir =
      (std::filesystem::path(::testing::TempDir()) / "extension_test_run").string();
  std::filesystem::remove_all(dir);
  auto run = Run::Create("ext", *c, dir, "vdn");
  ASSERT_TRUE(run.ok()) << run.status();
  ASSERT_TRUE((*run)->Start().ok());
  ASSERT_TRUE((*run)->Wait(absl::Minutes(2)));
  EXPECT_EQ((*run)->status().state, RunState::kCompleted) << (*run)->status().error;
  const Json config = RunConfigToJson(*c);
  EXPECT_EQ(config["mixer"]["name"].string(), "test_scaled_sum");
  EXPECT_EQ(config["mixer"]["test_scaled_sum"]["scale"].number(), 0.5);
  // Agreeing every step is easy: the greedy policy learns it (a random one wins 1/1024).
  auto eval = (*run)->Evaluate({ExecutionMode::kDecentralized}, 8, false);
  ASSERT_TRUE(eval.ok()) << eval.status();
  EXPECT_GE((*eval)[0].return_mean, 4.0);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace cadp
