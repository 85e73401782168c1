// The PyTorch oracle for the whole CADP agent (both advice paths, both modes), the QMIX and QPLEX
// mixers and one learner loss of each learner (the Q-learner with CADP, Weighted QMIX's
// max_q_learner, QTRAN's qtran_learner): tests/oracle/learner_oracle.py (Debian's python3-torch,
// float64) writes fixed weights, a padded batch, Q-values, confidences, losses and every
// parameter's gradient; the double instantiation must match to 1e-9 relative to each tensor's
// scale. Without torch these tests fail; they never skip.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>

#include "core/agents/agent_network.h"
#include "core/learners/max_q_learner.h"
#include "core/learners/q_learner.h"
#include "core/learners/qtran_learner.h"
#include "core/nn/oracle_fixture.h"

#ifndef CADP_LEARNER_ORACLE_FIXTURE
#error "CADP_LEARNER_ORACLE_FIXTURE must name the fixture file"
#endif

namespace cadp {
namespace {

using nn::Index;
using nn::MatrixD;

constexpr int kB = 3, kT = 4, kN = 3, kA = 4, kO = 5, kS = 8, kK = 2;

const nn::OracleFixture& Fixture() {
  static const auto* fixture = new nn::OracleFixture(
      CADP_LEARNER_ORACLE_FIXTURE, CADP_LEARNER_ORACLE_PYTHON, CADP_LEARNER_ORACLE_SCRIPT);
  return *fixture;
}

const MatrixD& At(const std::string& name) {
  EXPECT_TRUE(Fixture().error().empty()) << Fixture().error();
  EXPECT_TRUE(Fixture().Has(name)) << "fixture has no tensor " << name;
  return Fixture().At(name);
}

using nn::RelativeError;

EnvironmentSpec Spec() {
  EnvironmentSpec s;
  s.n_agents = kN;
  s.n_actions = kA;
  s.obs_size = kO;
  s.state_size = kS;
  s.unit_dim = 2;
  s.episode_limit = kT;
  return s;
}

EpisodeBatch Batch(const std::string& key = "") {
  EpisodeBatch b;
  b.batch_size = kB;
  b.max_t = kT;
  b.n_agents = kN;
  b.obs_size = kO;
  b.state_size = kS;
  b.n_actions = kA;
  b.Resize();
  auto copy = [](const MatrixD& m, auto* out) {
    out->resize(m.size());
    for (Index k = 0; k < m.size(); ++k) {
      (*out)[k] = static_cast<typename std::decay_t<decltype(*out)>::value_type>(m.data()[k]);
    }
  };
  copy(At("batch.obs"), &b.obs);
  copy(At("batch.state"), &b.state);
  copy(At("batch.avail"), &b.avail_actions);
  // A case may take other actions (CW-QMIX's batch holds greedy joint actions).
  const bool own = !key.empty() && Fixture().Has(key + ".batch.actions");
  copy(At(own ? key + ".batch.actions" : "batch.actions"), &b.actions);
  copy(At("batch.reward"), &b.reward);
  copy(At("batch.terminated"), &b.terminated);
  copy(At("batch.filled"), &b.filled);
  return b;
}

AgentConfig Agent(AdvicePath path) {
  AgentConfig c;
  c.kind = AgentKind::kCadp;
  c.advice_path = path;
  c.hidden_dim = 8;
  c.attention_heads = kK;
  c.attention_embed_dim = 4;
  return c;
}

void SetParameters(const nn::ParameterList<double>& params, const std::string& prefix) {
  for (const auto& p : params) {
    const MatrixD& v = At(prefix + p.name);
    ASSERT_EQ(v.size(), p.param->value.size()) << p.name;
    p.param->value =
        Eigen::Map<const MatrixD>(v.data(), p.param->value.rows(), p.param->value.cols());
  }
}

// Batch-major (b, t, ...) fixture rows to the learner's time-major (t, b, ...) rows.
MatrixD ToTimeMajor(const MatrixD& m, int per_slot) {
  MatrixD out(m.rows(), m.cols());
  for (int b = 0; b < kB; ++b) {
    for (int t = 0; t <= kT; ++t) {
      out.middleRows((static_cast<Index>(t) * kB + b) * per_slot, per_slot) =
          m.middleRows((static_cast<Index>(b) * (kT + 1) + t) * per_slot, per_slot);
    }
  }
  return out;
}

TEST(LearnerOracleTest, CadpAgentForwardMatchesPyTorch) {
  const EpisodeBatch batch = Batch();
  for (AdvicePath path : {AdvicePath::kHead, AdvicePath::kRecurrent}) {
    const std::string key = path == AdvicePath::kHead ? "agent_head." : "agent_recurrent.";
    Rng rng(1);
    AgentNetwork<double> net(Agent(path), kN, kA, kO, &rng);
    SetParameters(net.NamedParameters(), key);
    MatrixD x;
    BuildAgentInputs(net.layout(), batch, &x);
    for (ExecutionMode mode : {ExecutionMode::kCentralized, ExecutionMode::kDecentralized}) {
      nn::Tape<double> tape;
      auto out =
          net.Forward(tape, tape.Input(x), tape.Input(MatrixD::Zero(kB * kN, 8)), kT + 1, kB, mode);
      const bool c = mode == ExecutionMode::kCentralized;
      EXPECT_LT(RelativeError(out.q.value(),
                              ToTimeMajor(At(key + (c ? "q_centralized" : "q_decentralized")), kN)),
                1e-9)
          << key << (c ? "centralized" : "decentralized");
      if (c) {
        EXPECT_LT(
            RelativeError(out.confidence.value(), ToTimeMajor(At(key + "confidence"), kK * kN)),
            1e-9)
            << key;
      }
    }
  }
}

// |got - want| / |want| for a scalar of the fixture, expected below 1e-9; returns it.
double ExpectScalar(double got, const std::string& name) {
  const double want = At(name)(0, 0);
  const double error = std::abs(got - want) / std::max(std::abs(want), 1e-300);
  EXPECT_LT(error, 1e-9) << name << " " << got << " vs " << want;
  return error;
}

// Every parameter's gradient against "<key>.grad.<name>"; returns the largest relative error.
double ExpectGradients(const nn::ParameterList<double>& params, const std::string& key) {
  double worst = 0;
  for (const auto& p : params) {
    const MatrixD& want = At(key + ".grad." + p.name);
    const MatrixD got = Eigen::Map<const MatrixD>(p.param->grad.data(), want.rows(), want.cols());
    const double error = RelativeError(got, want);
    EXPECT_LT(error, 1e-9) << key << " d/d " << p.name;
    worst = std::max(worst, error);
  }
  return worst;
}

AgentConfig RnnAgent() {
  AgentConfig c;
  c.kind = AgentKind::kRnn;
  c.hidden_dim = 8;
  return c;
}

struct LearnerCase {
  std::string key;
  AdvicePath path;
  MixerConfig mixer;
  PruningNormalization normalization;
  double td_lambda = 0.0;
  bool double_q = true;
};

// The target networks carry weights of their own (the oracle's perturbed copies), so each part of
// the TD target is checked against the network it must read.
TEST(LearnerOracleTest, LearnerLossAndGradientsMatchPyTorch) {
  std::vector<LearnerCase> cases(6);
  cases[0].key = "qmix";
  cases[0].path = AdvicePath::kHead;
  cases[0].normalization = PruningNormalization::kMeanEntries;
  cases[1].key = "qmix2";
  cases[1].path = AdvicePath::kRecurrent;
  cases[1].mixer.Set("qmix", "hypernet_layers", 2);
  cases[1].normalization = PruningNormalization::kSumAgents;
  cases[2].key = "qplex";
  cases[2].path = AdvicePath::kHead;
  cases[2].mixer.name = "qplex";
  cases[2].mixer.Set("qplex", "attention_heads", 2).Set("qplex", "num_kernel", 2);
  cases[2].normalization = PruningNormalization::kMeanEntries;
  cases[3] = cases[0];
  cases[3].key = "qmix_lambda";
  cases[3].td_lambda = 0.6;
  cases[4] = cases[0];
  cases[4].key = "qmix_single_q";
  cases[4].double_q = false;
  // The QPLEX paper's general DMAQer (matrix-game configuration, at small sizes).
  cases[5].key = "qplex_general";
  cases[5].path = AdvicePath::kRecurrent;
  cases[5].mixer.name = "qplex";
  cases[5]
      .mixer.Set("qplex", "weights", "general")
      .Set("qplex", "weighted_head", true)
      .Set("qplex", "adv_hypernet_layers", 3)
      .Set("qplex", "adv_hypernet_embed", 4)
      .Set("qplex", "num_kernel", 3);
  cases[5].normalization = PruningNormalization::kMeanEntries;
  for (auto& c : cases) {
    c.mixer.Set("qmix", "embed_dim", 6)
        .Set("qmix", "hypernet_embed", 5)
        .Set("qplex", "embed_dim", 6)
        .Set("qplex", "attention_embed", 5);
  }
  const EpisodeBatch batch = Batch();
  for (const LearnerCase& c : cases) {
    LearnerConfig learner;
    learner.td_lambda = c.td_lambda;
    learner.double_q = c.double_q;
    PruningConfig pruning;
    pruning.normalization = c.normalization;
    auto l = BasicQLearner<double>::Create(Agent(c.path), c.mixer, learner, pruning, Spec(), 1);
    ASSERT_TRUE(l.ok()) << l.status();
    SetParameters((*l)->parameters(), c.key + ".");
    SetParameters((*l)->target_parameters(), c.key + ".target.");
    const LearnerStats stats = (*l)->ComputeGradients(batch, 0.7);
    ExpectScalar(stats.loss, c.key + ".loss");
    ExpectScalar(stats.td_loss, c.key + ".td_loss");
    ExpectScalar(stats.pruning_loss, c.key + ".pruning_loss");
    ExpectGradients((*l)->parameters(), c.key);
  }
}

// OW-QMIX and CW-QMIX (oxwhirl/wqmix's max_q_learner): the weighted QMIX loss, Q-hat*'s loss and
// the gradients of their weighted sum for all four networks. The target central networks carry
// weights of their own, and CW's batch holds greedy joint actions, so each branch of the weights
// counts (the oracle refuses a fixture that misses one).
TEST(LearnerOracleTest, WeightedQmixLossAndGradientsMatchPyTorch) {
  struct Case {
    std::string key;
    WqmixWeighting weighting;
    double alpha, qmix_coef, central_coef;
  };
  for (const Case& c : {Case{"ow_qmix", WqmixWeighting::kOptimistic, 0.3, 0.7, 1.3},
                        Case{"cw_qmix", WqmixWeighting::kCentral, 0.2, 1.2, 0.8}}) {
    MixerConfig mixer;
    mixer.Set("qmix", "embed_dim", 6)
        .Set("qmix", "hypernet_layers", 2)
        .Set("qmix", "hypernet_embed", 5);
    LearnerConfig learner;
    learner.wqmix = {.weighting = c.weighting,
                     .alpha = c.alpha,
                     .qmix_loss_coef = c.qmix_coef,
                     .central_loss_coef = c.central_coef,
                     .central_embed_dim = 7,
                     .central_hidden_dim = 6};
    auto l = BasicMaxQLearner<double>::Create(RnnAgent(), mixer, learner, Spec(), 1);
    ASSERT_TRUE(l.ok()) << l.status();
    SetParameters((*l)->parameters(), c.key + ".");
    SetParameters((*l)->target_parameters(), c.key + ".target.");
    const MaxQStats stats = (*l)->ComputeGradients(Batch(c.key));
    double worst = ExpectScalar(stats.loss, c.key + ".loss");
    worst = std::max(worst, ExpectScalar(stats.qmix_loss, c.key + ".qmix_loss"));
    worst = std::max(worst, ExpectScalar(stats.central_loss, c.key + ".central_loss"));
    worst = std::max(worst, ExpectScalar(stats.weight_mean, c.key + ".weight_mean"));
    worst = std::max(worst, ExpectGradients((*l)->parameters(), c.key));
    std::cout << c.key << ": largest relative error " << worst << "\n";
  }
}

// QTRAN-base (PyMARL's qtran_learner): L_td, L_opt, L_nopt and the gradients of their weighted
// sum, with double Q and a small joint network, and without double Q with a big one.
TEST(LearnerOracleTest, QtranLossAndGradientsMatchPyTorch) {
  struct Case {
    std::string key;
    bool double_q;
    QtranNetworkSize size;
    double lambda_opt, lambda_nopt;
  };
  for (const Case& c : {Case{"qtran", true, QtranNetworkSize::kSmall, 0.8, 0.3},
                        Case{"qtran_single_q", false, QtranNetworkSize::kBig, 1.0, 0.1}}) {
    LearnerConfig learner;
    learner.double_q = c.double_q;
    learner.qtran = {.lambda_opt = c.lambda_opt,
                     .lambda_nopt = c.lambda_nopt,
                     .embed_dim = 6,
                     .network_size = c.size};
    auto l = BasicQtranLearner<double>::Create(RnnAgent(), learner, Spec(), 1);
    ASSERT_TRUE(l.ok()) << l.status();
    SetParameters((*l)->parameters(), c.key + ".");
    SetParameters((*l)->target_parameters(), c.key + ".target.");
    const QtranStats stats = (*l)->ComputeGradients(Batch());
    double worst = ExpectScalar(stats.loss, c.key + ".loss");
    worst = std::max(worst, ExpectScalar(stats.td_loss, c.key + ".td_loss"));
    worst = std::max(worst, ExpectScalar(stats.opt_loss, c.key + ".opt_loss"));
    worst = std::max(worst, ExpectScalar(stats.nopt_loss, c.key + ".nopt_loss"));
    worst = std::max(worst, ExpectGradients((*l)->parameters(), c.key));
    std::cout << c.key << ": largest relative error " << worst << "\n";
  }
}

}  // namespace
}  // namespace cadp
