// The guides of docs/architecture.md, followed for real: an environment family, a mixer and an
// algorithm that live only in this file (each one class and one registration) train in a Run like
// the built-in ones, through RunConfig paths alone.
#include <filesystem>

#include "core/algorithms/algorithm.h"
#include "core/envs/registry.h"
#include "core/mixers/mixer.h"
#include "core/mixers/registry.h"
#include "core/nn/ops.h"
#include "core/runtime/presets.h"
#include "core/runtime/run.h"
#include "core/util/status_macros.h"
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

// An algorithm: a (1+1) evolution strategy over the agent network's weights (no gradients,
// no replay). Each iteration perturbs every weight by sigma * N(0, 1), plays one greedy episode
// per environment with the candidate, and keeps it when its mean return is at least the best so
// far (else it goes back to the best weights).
class HillClimbing : public Algorithm {
 public:
  explicit HillClimbing(const AlgorithmSetup& s)
      : rng_(Rng(s.seed).Fork(1)),
        net_(s.agent, s.spec.n_agents, s.spec.n_actions, s.spec.obs_size, &rng_),
        params_(net_.NamedParameters("agent")) {}

  const std::vector<LearnerMetric>& metrics() const override { return metrics_; }
  std::vector<std::pair<std::string, double>> CollectionFields(int64_t) const override {
    return {{"sigma", kSigma}};
  }
  absl::Status PrepareTraining() override { return absl::OkStatus(); }
  void ReleaseTraining() override {}

  absl::StatusOr<IterationResult> Iterate(EpisodeRunner& runner,
                                          const IterationContext& context) override {
    std::vector<nn::MatrixF> best;
    for (auto& p : params_) {
      best.push_back(p.param->value);
      for (nn::Index k = 0; k < p.param->value.size(); ++k) {
        p.param->value.data()[k] += static_cast<float>(kSigma * rng_.Normal());
      }
    }
    std::shared_ptr<const Policy> candidate = Policy::FromNetwork(net_);
    IterationResult r;
    ASSIGN_OR_RETURN(r.episodes, runner.Run(*candidate, context.behaviour,
                                            ActionSelector::Greedy(), rng_, nullptr));
    double mean = 0;
    for (const EpisodeSummary& e : r.episodes) mean += e.episode_return / r.episodes.size();
    const bool accept = mean >= best_return_;
    if (accept) {
      best_return_ = mean;
    } else {
      for (size_t k = 0; k < params_.size(); ++k) params_[k].param->value = best[k];
    }
    ++steps_;
    r.learner_steps = 1;
    r.metric_sums = {best_return_, accept ? 1.0 : 0.0};
    return r;
  }

  std::shared_ptr<const Policy> Snapshot() const override {
    return Policy::FromNetwork(const_cast<AgentNetwork<float>&>(net_));
  }
  int64_t train_steps() const override { return steps_; }
  void Save(bool, nn::TensorArchive* a) const override {
    nn::SaveParameters(params_, "hill", a);
    a->PutDouble("hill.best_return", best_return_);
    a->PutInt("hill.steps", steps_);
    a->PutRngState("hill.rng", rng_.state());
  }
  absl::Status Load(const nn::TensorArchive& a, bool) override {
    RETURN_IF_ERROR(nn::LoadParameters(a, "hill", params_));
    ASSIGN_OR_RETURN(best_return_, a.GetDouble("hill.best_return"));
    ASSIGN_OR_RETURN(steps_, a.GetInt("hill.steps"));
    ASSIGN_OR_RETURN(auto state, a.GetRngState("hill.rng"));
    rng_.set_state(state);
    return absl::OkStatus();
  }

 private:
  static constexpr double kSigma = 0.05;
  const std::vector<LearnerMetric> metrics_ = {{"best_return", "window.best_return"},
                                               {"accepted", "window.accepted"}};
  Rng rng_;
  AgentNetwork<float> net_;
  nn::ParameterList<float> params_;
  double best_return_ = -1e300;
  int64_t steps_ = 0;
};

// The algorithm's one registration.
CADP_REGISTER_ALGORITHM(test_hill_climbing, AlgorithmType{
    .name = "test_hill_climbing",
    .description = "test only: a (1+1) evolution strategy on the agent's weights",
    .create = [](const AlgorithmSetup& s) -> absl::StatusOr<std::unique_ptr<Algorithm>> {
      return std::make_unique<HillClimbing>(s);
    },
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

TEST(ExtensionTest, ATestOnlyAlgorithmTrainsInARunAndResumes) {
  auto c = PresetConfig("iql", "test/agree");
  ASSERT_TRUE(c.ok()) << c.status();
  for (const char* o : {"t_max=1500", "learner.name=test_hill_climbing", "agent.kind=rnn",
                        "agent.hidden_dim=8", "runner.parallel_envs=2",
                        "evaluation.test_interval=500", "evaluation.test_episodes=4",
                        "log_interval_t_env=250", "checkpoint.interval_t_env=500"}) {
    ASSERT_TRUE(ApplyRunConfigOverride(&*c, o).ok()) << o;
  }
  ASSERT_TRUE(ValidateRunConfig(*c).ok());
  const std::string dir =
      (std::filesystem::path(::testing::TempDir()) / "extension_algorithm_run").string();
  std::filesystem::remove_all(dir);
  {
    auto run = Run::Create("hill", *c, dir, "iql");
    ASSERT_TRUE(run.ok()) << run.status();
    ASSERT_TRUE((*run)->Start().ok());
    ASSERT_TRUE((*run)->Wait(absl::Minutes(2)));
    EXPECT_EQ((*run)->status().state, RunState::kCompleted) << (*run)->status().error;
    // Its own scalars are in the log under its own keys, with its collection field.
    const std::vector<Json> records = (*run)->Metrics();
    ASSERT_FALSE(records.empty());
    EXPECT_FALSE(records.back()["best_return"].is_null());
    EXPECT_GT(records.back()["accepted"].number(), 0.0);  // the share of candidates kept
    EXPECT_LE(records.back()["accepted"].number(), 1.0);
    EXPECT_EQ(records.back()["sigma"].number(), 0.05);
    EXPECT_TRUE(records.back()["epsilon"].is_null());
    // Both agents choosing "agree" is one bias away: hill climbing finds it (random: 1/1024).
    EXPECT_EQ(records.back()["best_return"].number(), 5.0);
    auto eval = (*run)->Evaluate({ExecutionMode::kDecentralized}, 4, false);
    ASSERT_TRUE(eval.ok()) << eval.status();
    EXPECT_EQ((*eval)[0].return_mean, 5.0);
  }
  // Reopened from its files: the checkpoint carries the algorithm's own entries.
  auto reopened = Run::Open("hill", dir);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  EXPECT_GT((*reopened)->status().train_steps, 0);
  auto eval = (*reopened)->Evaluate({ExecutionMode::kDecentralized}, 4, false);
  ASSERT_TRUE(eval.ok()) << eval.status();
  EXPECT_EQ((*eval)[0].return_mean, 5.0);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace cadp
