#include "core/algorithms/algorithm.h"

#include <memory>
#include <vector>

#include "core/envs/registry.h"
#include "core/util/logging.h"
#include "core/mixers/registry.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

using ::testing::HasSubstr;

EpisodeRunner MatrixRunner(int envs, uint64_t seed) {
  std::vector<std::unique_ptr<Environment>> list;
  for (int i = 0; i < envs; ++i) {
    auto env = MakeEnvironment("matrix/climbing", EnvironmentOptions(), seed + i);
    CADP_CHECK(env.ok()) << env.status();
    list.push_back(std::move(*env));
  }
  return EpisodeRunner(std::move(list));
}

AlgorithmSetup QmixSetup(const EnvironmentSpec& spec) {
  AlgorithmSetup s;
  s.agent.kind = AgentKind::kCadp;
  s.agent.hidden_dim = 8;
  s.agent.attention_embed_dim = 4;
  s.mixer.name = "qmix";
  s.learner.batch_size = 4;
  s.learner.buffer_size = 16;
  s.learner.target_update_interval_episodes = 6;
  s.learner.threads = 1;
  s.exploration.epsilon_anneal_t_env = 40;
  s.spec = spec;
  s.seed = 7;
  return s;
}

// The other value-decomposition algorithms at small sizes: RNN agents, as their presets.
AlgorithmSetup WeightedQmixSetup(const EnvironmentSpec& spec, WqmixWeighting weighting) {
  AlgorithmSetup s = QmixSetup(spec);
  s.agent.kind = AgentKind::kRnn;
  s.learner.name = "max_q_learner";
  s.learner.optimizer = OptimizerKind::kRmsProp;
  s.learner.wqmix.weighting = weighting;
  s.learner.wqmix.alpha = 0.5;
  s.learner.wqmix.central_embed_dim = 16;
  s.learner.wqmix.central_hidden_dim = 8;
  return s;
}

AlgorithmSetup QtranSetup(const EnvironmentSpec& spec) {
  AlgorithmSetup s = QmixSetup(spec);
  s.agent.kind = AgentKind::kRnn;
  s.mixer.name = "none";
  s.learner.name = "qtran_learner";
  s.learner.optimizer = OptimizerKind::kRmsProp;
  s.learner.qtran.embed_dim = 8;
  return s;
}

// Every replay algorithm's setup, by name, for the tests that hold for all of them.
std::vector<std::pair<std::string, AlgorithmSetup>> ReplaySetups(const EnvironmentSpec& spec) {
  return {{"q_learner", QmixSetup(spec)},
          {"max_q_learner (OW)", WeightedQmixSetup(spec, WqmixWeighting::kOptimistic)},
          {"max_q_learner (CW)", WeightedQmixSetup(spec, WqmixWeighting::kCentral)},
          {"qtran_learner", QtranSetup(spec)}};
}

// One iteration as the Run drives it, with the algorithm's own latest snapshot.
IterationResult Step(Algorithm& algorithm, EpisodeRunner& runner, int64_t* t_env,
                     int64_t* episode) {
  std::shared_ptr<const Policy> policy = algorithm.Snapshot();
  IterationContext context;
  context.t_env = *t_env;
  context.episode = *episode;
  context.pruning_weight = *t_env > 20 ? 0.5 : 0.0;
  context.behaviour = ExecutionMode::kCentralized;
  context.policy = policy.get();
  auto result = algorithm.Iterate(runner, context);
  CADP_CHECK(result.ok()) << result.status();
  for (const EpisodeSummary& e : result->episodes) {
    *t_env += e.length;
    ++*episode;
  }
  return *result;
}

TEST(AlgorithmRegistryTest, TheQLearnerIsRegisteredAndUnknownNamesAreRefused) {
  const AlgorithmType* type = FindAlgorithmType("q_learner");
  ASSERT_NE(type, nullptr);
  EXPECT_TRUE(type->create && type->estimate_memory);
  EXPECT_EQ(FindAlgorithmType("ppo_learner_not_yet"), nullptr);
  EXPECT_THAT(KnownAlgorithmNames(), HasSubstr("q_learner"));
  EpisodeRunner runner = MatrixRunner(1, 1);
  AlgorithmSetup setup = QmixSetup(runner.spec());
  setup.learner.name = "sarsa";
  auto made = CreateAlgorithm(setup);
  ASSERT_FALSE(made.ok());
  EXPECT_EQ(made.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(made.status().message(), HasSubstr("q_learner"));
}

// The seam's contract: what Save writes is the algorithm's whole state, so a fresh algorithm
// loaded from it continues exactly (the same episodes, losses and weights), with its replay data
// included; without the data it still restores the weights and refills its buffer.
void ExpectSaveAndLoadContinueBitExactly(const AlgorithmSetup& setup) {
  EpisodeRunner runner_a = MatrixRunner(2, 1), runner_b = MatrixRunner(2, 1);
  auto a = CreateAlgorithm(setup);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE((*a)->PrepareTraining().ok());
  int64_t t_env = 0, episode = 0;
  int steps = 0;
  for (int i = 0; i < 12; ++i) steps += Step(**a, runner_a, &t_env, &episode).learner_steps;
  ASSERT_GT(steps, 0) << "the buffer never held a batch";
  EXPECT_EQ((*a)->train_steps(), steps);
  nn::TensorArchive archive;
  (*a)->Save(/*include_data=*/true, &archive);
  EXPECT_TRUE(archive.Contains("replay.included"));
  EXPECT_TRUE(archive.Contains("rng.sample.0"));

  auto b = CreateAlgorithm(setup);
  ASSERT_TRUE(b.ok());
  ASSERT_TRUE((*b)->Load(archive, /*load_data=*/true).ok());
  EXPECT_EQ((*b)->train_steps(), (*a)->train_steps());
  // The environments' own streams are the Run's to restore; here both runners start alike.
  for (int i = 0; i < runner_a.size(); ++i) {
    runner_b.env(i).set_random_state(runner_a.env(i).random_state());
  }
  int64_t t_b = t_env, episode_b = episode;
  // Past a target update (every 6 episodes), so the restored targets are read too.
  for (int i = 0; i < 4; ++i) {
    const IterationResult ra = Step(**a, runner_a, &t_env, &episode);
    const IterationResult rb = Step(**b, runner_b, &t_b, &episode_b);
    ASSERT_EQ(ra.learner_steps, 1);
    ASSERT_EQ(ra.metric_sums.size(), (*a)->metrics().size());
    ASSERT_EQ(ra.metric_sums, rb.metric_sums) << "iteration " << i;
    ASSERT_EQ(ra.episodes.size(), rb.episodes.size());
    for (size_t e = 0; e < ra.episodes.size(); ++e) {
      EXPECT_EQ(ra.episodes[e].episode_return, rb.episodes[e].episode_return);
    }
  }
  EXPECT_EQ((*a)->Snapshot()->tensors()[0].data, (*b)->Snapshot()->tensors()[0].data);

  // Without the data: the weights come back, the buffer is empty until it refills.
  auto c = CreateAlgorithm(setup);
  ASSERT_TRUE(c.ok());
  ASSERT_TRUE((*c)->Load(archive, /*load_data=*/false).ok());
  int64_t t_c = 0, episode_c = 0;
  EXPECT_EQ(Step(**c, runner_b, &t_c, &episode_c).learner_steps, 0);
}

TEST(QLearningAlgorithmTest, SaveAndLoadContinueBitExactly) {
  EpisodeRunner runner = MatrixRunner(1, 1);
  for (const auto& [name, setup] : ReplaySetups(runner.spec())) {
    SCOPED_TRACE(name);
    ExpectSaveAndLoadContinueBitExactly(setup);
  }
}

// A checkpoint of one algorithm does not load into another: the entries differ (Weighted QMIX's
// central networks, QTRAN's joint network), and Load says which is missing or mis-shaped.
TEST(QLearningAlgorithmTest, ACheckpointDoesNotLoadIntoAnotherAlgorithm) {
  EpisodeRunner runner = MatrixRunner(1, 1);
  const auto setups = ReplaySetups(runner.spec());
  for (size_t from = 0; from < setups.size(); ++from) {
    auto a = CreateAlgorithm(setups[from].second);
    ASSERT_TRUE(a.ok()) << a.status();
    nn::TensorArchive archive;
    (*a)->Save(/*include_data=*/false, &archive);
    for (size_t to = 0; to < setups.size(); ++to) {
      if (setups[to].second.learner.name == setups[from].second.learner.name) continue;
      auto b = CreateAlgorithm(setups[to].second);
      ASSERT_TRUE(b.ok());
      const absl::Status st = (*b)->Load(archive, false);
      EXPECT_FALSE(st.ok()) << setups[from].first << " into " << setups[to].first;
    }
  }
}

TEST(AlgorithmRegistryTest, WeightedQmixAndQtranAreRegisteredAndRefuseWhatTheyDoNotTrain) {
  EpisodeRunner runner = MatrixRunner(1, 1);
  const EnvironmentSpec spec = runner.spec();
  for (const char* name : {"max_q_learner", "qtran_learner"}) {
    const AlgorithmType* type = FindAlgorithmType(name);
    ASSERT_NE(type, nullptr) << name;
    EXPECT_TRUE(type->validate && type->create && type->estimate_memory) << name;
    EXPECT_THAT(KnownAlgorithmNames(), HasSubstr(name));
  }
  const auto refused = [](const AlgorithmSetup& s, const std::string& field) {
    auto made = CreateAlgorithm(s);
    ASSERT_FALSE(made.ok()) << field;
    EXPECT_EQ(made.status().code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_THAT(made.status().message(), HasSubstr(field));
  };
  AlgorithmSetup w = WeightedQmixSetup(spec, WqmixWeighting::kCentral);
  w.agent.kind = AgentKind::kCadp;
  refused(w, "agent.kind");
  w = WeightedQmixSetup(spec, WqmixWeighting::kCentral);
  w.mixer.name = "qplex";
  refused(w, "mixer.name");
  w = WeightedQmixSetup(spec, WqmixWeighting::kCentral);
  w.learner.double_q = false;
  refused(w, "learner.double_q");
  w = WeightedQmixSetup(spec, WqmixWeighting::kCentral);
  w.learner.wqmix.alpha = 0;
  refused(w, "learner.wqmix.alpha");
  w = WeightedQmixSetup(spec, WqmixWeighting::kCentral);
  w.learner.wqmix.central_embed_dim = 0;
  refused(w, "learner.wqmix.central_embed_dim");
  AlgorithmSetup q = QtranSetup(spec);
  q.mixer.name = "qmix";
  refused(q, "mixer.name");
  q = QtranSetup(spec);
  q.agent.kind = AgentKind::kCadp;
  refused(q, "agent.kind");
  q = QtranSetup(spec);
  q.learner.qtran.lambda_nopt = -1;
  refused(q, "learner.qtran.lambda_nopt");
}

TEST(AlgorithmRegistryTest, EveryReplayAlgorithmsMemoryEstimateCountsItsReplayBufferExactly) {
  EpisodeRunner runner = MatrixRunner(1, 1);
  for (auto [name, setup] : ReplaySetups(runner.spec())) {
    const AlgorithmType* type = FindAlgorithmType(setup.learner.name);
    ASSERT_NE(type, nullptr) << name;
    const AlgorithmMemory small = type->estimate_memory(setup);
    setup.learner.buffer_size *= 3;
    const AlgorithmMemory large = type->estimate_memory(setup);
    EXPECT_GT(small.data_bytes, 0) << name;
    EXPECT_EQ(large.data_bytes, 3 * small.data_bytes) << name;
    EXPECT_EQ(large.parameter_bytes, small.parameter_bytes) << name;
    EXPECT_GT(small.batch_bytes, 0) << name;
    EXPECT_GT(small.parameter_bytes, 0) << name;
  }
}

TEST(QLearningAlgorithmTest, EachAlgorithmReportsItsLossTermsByName) {
  EpisodeRunner runner = MatrixRunner(1, 1);
  const auto keys_of = [](const AlgorithmSetup& s) {
    auto a = CreateAlgorithm(s);
    CADP_CHECK(a.ok()) << a.status();
    std::vector<std::string> keys;
    for (const LearnerMetric& m : (*a)->metrics()) keys.push_back(m.key);
    return keys;
  };
  EXPECT_THAT(
      keys_of(WeightedQmixSetup(runner.spec(), WqmixWeighting::kOptimistic)),
      ::testing::ElementsAre("loss", "qmix_loss", "central_loss", "grad_norm", "q_taken_mean",
                             "central_q_taken_mean", "target_mean", "weight_mean"));
  EXPECT_THAT(keys_of(QtranSetup(runner.spec())),
              ::testing::ElementsAre("loss", "td_loss", "opt_loss", "nopt_loss", "grad_norm",
                                     "q_taken_mean", "target_mean", "v_mean"));
}

TEST(QLearningAlgorithmTest, ReportsItsMetricsByNameAndEpsilonAsItsCollectionField) {
  EpisodeRunner runner = MatrixRunner(1, 1);
  auto a = CreateAlgorithm(QmixSetup(runner.spec()));
  ASSERT_TRUE(a.ok());
  std::vector<std::string> keys;
  for (const LearnerMetric& m : (*a)->metrics()) keys.push_back(m.key);
  EXPECT_THAT(keys, ::testing::ElementsAre("td_loss", "pruning_loss", "grad_norm", "q_taken_mean",
                                           "target_mean", "self_confidence"));
  const auto fields = (*a)->CollectionFields(20);  // half-way through the 40-step anneal
  ASSERT_EQ(fields.size(), 1u);
  EXPECT_EQ(fields[0].first, "epsilon");
  EXPECT_DOUBLE_EQ(fields[0].second, 1.0 + (0.05 - 1.0) * 0.5);
}

}  // namespace
}  // namespace cadp
