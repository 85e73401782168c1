#include "core/learners/q_learner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "core/util/logging.h"
#include "core/util/parallel.h"

namespace cadp {
namespace {

EnvironmentSpec SmallSpec() {
  EnvironmentSpec s;
  s.n_agents = 3;
  s.n_actions = 4;
  s.obs_size = 5;
  s.state_size = 9;
  s.unit_dim = 2;
  s.episode_limit = 6;
  return s;
}

// B random episodes of lengths in [2, T]; the last action of each agent is sometimes unavailable.
EpisodeBatch RandomBatch(const EnvironmentSpec& spec, int B, int T, uint64_t seed) {
  Rng rng(seed);
  EpisodeBatch b;
  b.batch_size = B;
  b.max_t = T;
  b.n_agents = spec.n_agents;
  b.obs_size = spec.obs_size;
  b.state_size = spec.state_size;
  b.n_actions = spec.n_actions;
  b.Resize();
  const int N = spec.n_agents, A = spec.n_actions;
  std::fill(b.obs.begin(), b.obs.end(), 0.0f);
  std::fill(b.state.begin(), b.state.end(), 0.0f);
  std::fill(b.avail_actions.begin(), b.avail_actions.end(), 0);
  std::fill(b.actions.begin(), b.actions.end(), 0);
  std::fill(b.reward.begin(), b.reward.end(), 0.0f);
  std::fill(b.terminated.begin(), b.terminated.end(), 0);
  std::fill(b.filled.begin(), b.filled.end(), 0);
  for (int e = 0; e < B; ++e) {
    const int len = e == 0 ? T : 2 + static_cast<int>(rng.UniformInt(T - 1));
    const bool terminal = e % 2 == 0;
    for (int t = 0; t <= len; ++t) {
      for (int k = 0; k < N * spec.obs_size; ++k) {
        b.obs[(static_cast<size_t>(e) * (T + 1) + t) * N * spec.obs_size + k] =
            static_cast<float>(rng.Uniform(-1, 1));
      }
      for (int k = 0; k < spec.state_size; ++k) {
        b.state[(static_cast<size_t>(e) * (T + 1) + t) * spec.state_size + k] =
            static_cast<float>(rng.Uniform(-1, 1));
      }
      for (int i = 0; i < N; ++i) {
        for (int a = 0; a < A; ++a) {
          b.avail_actions[((static_cast<size_t>(e) * (T + 1) + t) * N + i) * A + a] =
              (a < A - 1 || rng.Uniform() < 0.5) ? 1 : 0;
        }
      }
    }
    for (int t = 0; t < len; ++t) {
      const size_t bt = static_cast<size_t>(e) * T + t;
      b.filled[bt] = 1;
      b.reward[bt] = static_cast<float>(rng.Uniform(0, 1));
      b.terminated[bt] = terminal && t == len - 1;
      for (int i = 0; i < N; ++i) {
        int a;
        do {
          a = static_cast<int>(rng.UniformInt(A));
        } while (!b.avail_actions[((static_cast<size_t>(e) * (T + 1) + t) * N + i) * A + a]);
        b.actions[bt * N + i] = a;
      }
    }
  }
  return b;
}

struct Configs {
  AgentConfig agent;
  MixerConfig mixer;
  LearnerConfig learner;
  PruningConfig pruning;
};

std::vector<Configs> AllConfigs() {
  std::vector<Configs> out;
  for (const char* mixer : {"none", "vdn", "qmix", "qplex"}) {
    Configs s;
    s.agent.hidden_dim = 8;
    s.agent.attention_heads = 2;
    s.agent.attention_embed_dim = 4;
    s.mixer.name = mixer;
    s.mixer.Set("qmix", "embed_dim", 6)
        .Set("qplex", "embed_dim", 6)
        .Set("qplex", "attention_embed", 5)
        .Set("qplex", "adv_hypernet_embed", 5);
    out.push_back(s);
  }
  out[1].agent.kind = AgentKind::kRnn;
  out[2].agent.advice_path = AdvicePath::kRecurrent;
  out[2].learner.td_lambda = 0.6;
  out[3].pruning.normalization = PruningNormalization::kSumAgents;
  out[3].agent.mask_dead_agents = true;
  return out;
}

TEST(QLearnerTest, CreateRejectsBadConfigs) {
  Configs s;
  s.learner.lr = 0;
  EXPECT_EQ(
      QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, SmallSpec(), 1).status().code(),
      absl::StatusCode::kInvalidArgument);
  Configs q;
  q.mixer.name = "qplex";
  EnvironmentSpec spec = SmallSpec();
  spec.unit_dim = 0;
  EXPECT_FALSE(QLearner::Create(q.agent, q.mixer, q.learner, q.pruning, spec, 1).ok());
}

// The learner's loss is differentiable in every parameter as its gradient says (double, central
// differences on a sample of entries of every tensor).
TEST(QLearnerTest, LossGradientsMatchFiniteDifferences) {
  const EnvironmentSpec spec = SmallSpec();
  const EpisodeBatch batch = RandomBatch(spec, 3, 4, 5);
  for (const Configs& s : AllConfigs()) {
    auto l = BasicQLearner<double>::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 2);
    ASSERT_TRUE(l.ok()) << l.status();
    BasicQLearner<double>& learner = **l;
    learner.ComputeGradients(batch, 0.7);
    std::vector<nn::MatrixD> grads;
    for (const auto& p : learner.parameters()) grads.push_back(p.param->grad);
    Rng pick(9);
    double worst = 0;
    std::string where;
    for (size_t k = 0; k < learner.parameters().size(); ++k) {
      // QPLEX: the detached advantage term moves under finite differences of everything but
      // lambda's parameters (the PyTorch oracle checks the rest).
      if (s.mixer.name == "qplex" &&
          learner.parameters()[k].name.find("si_weight") == std::string::npos) {
        continue;
      }
      auto* p = learner.parameters()[k].param;
      for (int sample = 0; sample < 4; ++sample) {
        const nn::Index e = static_cast<nn::Index>(pick.UniformInt(p->value.size()));
        double& x = p->value.data()[e];
        const double saved = x, h = 1e-6;
        x = saved + h;
        const double up = learner.ComputeGradients(batch, 0.7).loss;
        x = saved - h;
        const double down = learner.ComputeGradients(batch, 0.7).loss;
        x = saved;
        const double numeric = (up - down) / (2 * h), analytic = grads[k].data()[e];
        const double err =
            std::abs(numeric - analytic) / std::max({1.0, std::abs(numeric), std::abs(analytic)});
        if (err > worst) {
          worst = err;
          where = learner.parameters()[k].name;
        }
      }
    }
    EXPECT_LT(worst, 1e-6) << where << " mixer " << s.mixer.name;
  }
}

// A sharded step (learner.threads > 1) computes the whole batch's loss and gradient: in double
// the shards' weighted gradients, summed, equal the one-shard gradient to rounding, for every
// agent and mixer (QPLEX's regularizer included), with uneven shards (7 episodes in 2 and 3).
TEST(QLearnerTest, ShardedGradientsEqualTheOneShardGradients) {
  const EnvironmentSpec spec = SmallSpec();
  const EpisodeBatch batch = RandomBatch(spec, 7, 5, 13);
  for (const Configs& s : AllConfigs()) {
    auto one = BasicQLearner<double>::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 4);
    ASSERT_TRUE(one.ok()) << one.status();
    const LearnerStats want = (*one)->ComputeGradients(batch, 0.7);
    for (int threads : {2, 3}) {
      LearnerConfig lc = s.learner;
      lc.threads = threads;
      auto sharded = BasicQLearner<double>::Create(s.agent, s.mixer, lc, s.pruning, spec, 4);
      ASSERT_TRUE(sharded.ok()) << sharded.status();
      const LearnerStats got = (*sharded)->ComputeGradients(batch, 0.7);
      const std::string what = "mixer " + s.mixer.name +
                               " threads " + std::to_string(threads);
      EXPECT_NEAR(got.loss, want.loss, 1e-12) << what;
      EXPECT_NEAR(got.td_loss, want.td_loss, 1e-12) << what;
      EXPECT_NEAR(got.pruning_loss, want.pruning_loss, 1e-12) << what;
      ASSERT_EQ(got.mixer_losses.size(), want.mixer_losses.size()) << what;
      for (size_t k = 0; k < got.mixer_losses.size(); ++k) {
        EXPECT_EQ(got.mixer_losses[k].first, want.mixer_losses[k].first) << what;
        EXPECT_NEAR(got.mixer_losses[k].second, want.mixer_losses[k].second, 1e-12) << what;
      }
      EXPECT_NEAR(got.grad_norm, want.grad_norm, 1e-10) << what;
      EXPECT_NEAR(got.q_taken_mean, want.q_taken_mean, 1e-12) << what;
      EXPECT_NEAR(got.td_error_abs, want.td_error_abs, 1e-12) << what;
      EXPECT_NEAR(got.self_confidence, want.self_confidence, 1e-12) << what;
      const auto& a = (*one)->parameters();
      const auto& b = (*sharded)->parameters();
      ASSERT_EQ(a.size(), b.size());
      for (size_t k = 0; k < a.size(); ++k) {
        const double scale = std::max(1.0, a[k].param->grad.cwiseAbs().maxCoeff());
        EXPECT_LT((a[k].param->grad - b[k].param->grad).cwiseAbs().maxCoeff() / scale, 1e-12)
            << a[k].name << " " << what;
      }
    }
  }
}

// Float32, two shards: training steps match the one-shard learner's to float rounding, and are
// bit-identical run to run, whether the shards ran on two threads or one after another.
TEST(QLearnerTest, TwoShardsAreBitReproducibleAndCloseToOne) {
  const EnvironmentSpec spec = SmallSpec();
  Configs s = AllConfigs()[2];  // QMIX, recurrent advice path, TD(lambda)
  auto make = [&](int threads) {
    LearnerConfig lc = s.learner;
    lc.threads = threads;
    auto l = QLearner::Create(s.agent, s.mixer, lc, s.pruning, spec, 6);
    CADP_CHECK(l.ok()) << l.status();
    return *std::move(l);
  };
  auto train = [&](QLearner& l) {
    for (int step = 0; step < 4; ++step) l.Train(RandomBatch(spec, 8, 5, 100 + step), 0.5);
  };
  auto one = make(1), first = make(2), second = make(2), serial = make(2);
  train(*one);
  train(*first);
  train(*second);
  const int cap = LearnerThreadCap();
  SetLearnerThreadCap(1);  // both shards on the calling thread
  train(*serial);
  SetLearnerThreadCap(cap);
  for (size_t k = 0; k < one->parameters().size(); ++k) {
    const auto& v1 = one->parameters()[k].param->value;
    const auto& v2 = first->parameters()[k].param->value;
    const std::string name = one->parameters()[k].name;
    EXPECT_TRUE(v2 == second->parameters()[k].param->value) << name;
    EXPECT_TRUE(v2 == serial->parameters()[k].param->value) << name;
    EXPECT_LT((v1 - v2).cwiseAbs().maxCoeff(), 1e-5f) << name;
  }
}

// Padding and post-terminal steps do not count: junk written into them changes nothing.
TEST(QLearnerTest, PaddingIsIgnored) {
  const EnvironmentSpec spec = SmallSpec();
  EpisodeBatch batch = RandomBatch(spec, 4, 5, 3);
  EpisodeBatch junk = batch;
  // The same junk in one valid step: the control that the comparison below can see a change.
  EpisodeBatch valid_junk = batch;
  const int N = spec.n_agents;
  int padded = 0, post_terminal = 0;
  for (int e = 0; e < 4; ++e) {
    for (int t = 0; t < 5; ++t) {
      const size_t bt = static_cast<size_t>(e) * 5 + t;
      if (batch.filled[bt]) continue;
      ++padded;
      junk.reward[bt] = 100;
      for (int i = 0; i < N; ++i) junk.actions[bt * N + i] = 1;
      if (t > 0 && batch.terminated[bt - 1]) {
        junk.filled[bt] = 1;  // a step after the terminal one, marked filled: masked all the same
        ++post_terminal;
      }
    }
  }
  ASSERT_GT(padded, 0) << "the batch has no padding to ignore";
  ASSERT_GT(post_terminal, 0) << "the batch has no terminal episode shorter than the batch";
  ASSERT_TRUE(batch.filled[1]);
  valid_junk.reward[1] = 100;
  for (const Configs& s : AllConfigs()) {
    auto a = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 4);
    auto b = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 4);
    auto c = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 4);
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    const LearnerStats sa = (*a)->ComputeGradients(batch, 1.0);
    const LearnerStats sb = (*b)->ComputeGradients(junk, 1.0);
    const LearnerStats sc = (*c)->ComputeGradients(valid_junk, 1.0);
    EXPECT_EQ(sa.td_loss, sb.td_loss);
    EXPECT_EQ(sa.pruning_loss, sb.pruning_loss);
    EXPECT_NE(sa.td_loss, sc.td_loss);
  }
}

TEST(QLearnerTest, TrainingFitsABatchAndPruningRaisesSelfConfidence) {
  const EnvironmentSpec spec = SmallSpec();
  const EpisodeBatch batch = RandomBatch(spec, 4, 5, 8);
  Configs s = AllConfigs()[2];
  s.learner.lr = 3e-3;
  auto l = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 1);
  ASSERT_TRUE(l.ok());
  const LearnerStats first = (*l)->Train(batch, 0.0);
  LearnerStats last;
  for (int k = 0; k < 200; ++k) last = (*l)->Train(batch, 0.0);
  EXPECT_LT(last.td_loss, 0.5 * first.td_loss);
  EXPECT_EQ(last.train_steps, 201);
  const double before = last.self_confidence;
  for (int k = 0; k < 300; ++k) last = (*l)->Train(batch, 5.0);
  EXPECT_GT(last.self_confidence, before);
  EXPECT_GT(last.self_confidence, 0.9);
}

TEST(QLearnerTest, UpdateTargetsAndSnapshotCopyTheWeights) {
  const EnvironmentSpec spec = SmallSpec();
  const EpisodeBatch batch = RandomBatch(spec, 2, 4, 1);
  Configs s = AllConfigs()[2];
  auto l = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 1);
  ASSERT_TRUE(l.ok());
  auto before = (*l)->Snapshot();
  (*l)->Train(batch, 0.5);
  auto after = (*l)->Snapshot();
  EXPECT_NE(before->tensors()[0].data, after->tensors()[0].data);
  EXPECT_EQ(after->tensors()[0].data.size(),
            static_cast<size_t>((*l)->parameters()[0].param->value.size()));
  for (nn::Index k = 0; k < (*l)->parameters()[0].param->value.size(); ++k) {
    EXPECT_EQ(after->tensors()[0].data[k], (*l)->parameters()[0].param->value.data()[k]);
  }
  // The target is still the initial network: one more step from a learner whose target was
  // updated differs.
  nn::TensorArchive archive;
  (*l)->Save(&archive);
  auto twin = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 1);
  ASSERT_TRUE(twin.ok());
  ASSERT_TRUE((*twin)->Load(archive).ok());
  (*twin)->UpdateTargets();
  EXPECT_NE((*l)->ComputeGradients(batch, 0.5).td_loss,
            (*twin)->ComputeGradients(batch, 0.5).td_loss);
}

// Save then Load into a learner of another seed: the next steps are bit-identical.
TEST(QLearnerTest, SaveLoadContinuesBitIdentically) {
  const EnvironmentSpec spec = SmallSpec();
  for (const Configs& base : AllConfigs()) {
    for (OptimizerKind opt : {OptimizerKind::kAdam, OptimizerKind::kRmsProp}) {
      Configs s = base;
      s.learner.optimizer = opt;
      auto a = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 1);
      ASSERT_TRUE(a.ok());
      for (int k = 0; k < 3; ++k) (*a)->Train(RandomBatch(spec, 3, 4, k), 0.5);
      (*a)->UpdateTargets();
      (*a)->Train(RandomBatch(spec, 3, 4, 10), 0.5);
      nn::TensorArchive archive;
      (*a)->Save(&archive);
      auto parsed = nn::TensorArchive::Parse(archive.Serialize());
      ASSERT_TRUE(parsed.ok());
      auto b = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 99);
      ASSERT_TRUE(b.ok());
      ASSERT_TRUE((*b)->Load(*parsed).ok());
      for (int k = 0; k < 2; ++k) {
        const EpisodeBatch batch = RandomBatch(spec, 3, 4, 20 + k);
        const LearnerStats sa = (*a)->Train(batch, 0.5), sb = (*b)->Train(batch, 0.5);
        EXPECT_EQ(sa.loss, sb.loss);
        EXPECT_EQ(sa.grad_norm, sb.grad_norm);
        EXPECT_EQ(sa.train_steps, sb.train_steps);
      }
      for (size_t k = 0; k < (*a)->parameters().size(); ++k) {
        EXPECT_EQ((*a)->parameters()[k].param->value, (*b)->parameters()[k].param->value);
      }
      // A foreign archive is refused.
      nn::TensorArchive empty;
      EXPECT_FALSE((*b)->Load(empty).ok());
    }
  }
}

// The learner's centralized unroll and the acting Policy are two implementations of one network:
// on a batch where agent 2 dies (only the no-op available from t = 2 on), with dead agents left
// out of the attention, VDN's Q_tot of the taken actions is the sum of the Policy's per-step Q.
// A dead-agent mask that differs between training and acting shows here.
TEST(QLearnerTest, LearnerAndPolicyAgreeOnDeadAgents) {
  const EnvironmentSpec spec = SmallSpec();
  const int B = 3, T = 4, N = spec.n_agents, A = spec.n_actions, O = spec.obs_size;
  EpisodeBatch batch = RandomBatch(spec, B, T, 6);
  int dead_steps = 0;
  for (int e = 0; e < B; ++e) {
    for (int t = 2; t <= T; ++t) {
      const size_t bt = static_cast<size_t>(e) * (T + 1) + t;
      for (int a = 0; a < A; ++a) batch.avail_actions[(bt * N + 2) * A + a] = a == 0 ? 1 : 0;
      if (t < T) {
        batch.actions[(static_cast<size_t>(e) * T + t) * N + 2] = 0;
        dead_steps += batch.filled[static_cast<size_t>(e) * T + t];
      }
    }
  }
  ASSERT_GT(dead_steps, 0);
  Configs s = AllConfigs()[1];
  s.agent.kind = AgentKind::kCadp;
  s.agent.mask_dead_agents = true;
  auto l = QLearner::Create(s.agent, s.mixer, s.learner, s.pruning, spec, 3);
  ASSERT_TRUE(l.ok()) << l.status();
  const std::vector<double> q_tot = (*l)->MixedQValues(batch);
  auto policy = (*l)->Snapshot();
  int compared = 0;
  for (int e = 0; e < B; ++e) {
    std::vector<float> hidden(static_cast<size_t>(N) * policy->hidden_size(), 0.0f), q(N * A);
    std::vector<int32_t> last(N, -1);
    for (int t = 0; t < T && batch.filled[static_cast<size_t>(e) * T + t]; ++t) {
      const size_t slot = static_cast<size_t>(e) * (T + 1) + t;
      const std::vector<float> obs(batch.obs.begin() + slot * N * O,
                                   batch.obs.begin() + (slot + 1) * N * O);
      const std::vector<uint8_t> avail(batch.avail_actions.begin() + slot * N * A,
                                       batch.avail_actions.begin() + (slot + 1) * N * A);
      ASSERT_TRUE(policy
                      ->Step(ExecutionMode::kCentralized, obs, last, hidden, absl::MakeSpan(hidden),
                             absl::MakeSpan(q), {}, avail)
                      .ok());
      double sum = 0;
      for (int i = 0; i < N; ++i) {
        last[i] = batch.actions[(static_cast<size_t>(e) * T + t) * N + i];
        sum += q[i * A + last[i]];
      }
      EXPECT_NEAR(q_tot[static_cast<size_t>(e) * T + t], sum, 1e-4)
          << "episode " << e << " t " << t;
      ++compared;
    }
  }
  EXPECT_GT(compared, B * 2);
}

}  // namespace
}  // namespace cadp
