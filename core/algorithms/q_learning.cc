// The Q-learner family ("q_learner": IQL, VDN, QMIX and QPLEX, with or without CADP) as an
// Algorithm: PyMARL's run.py around core/learners' QLearner. Its data-collection strategy is
// episode replay: each iteration plays one episode per training environment with the
// epsilon-greedy behaviour policy (epsilon from exploration.*, linear in t_env), inserts them into
// the replay buffer, takes one learner step once the buffer holds a batch, and updates the target
// networks every learner.target_update_interval_episodes episodes.
//
// Checkpoint entries (names as the Run wrote them before this seam, so older checkpoints load):
// the learner's "learner.*", last_target_update_episode, rng.sample and rng.explore, and
// replay.included with the buffer under "replay.".
#include <memory>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/algorithms/algorithm.h"
#include "core/envs/episode_batch.h"
#include "core/learners/q_learner.h"
#include "core/mixers/registry.h"
#include "core/rollout/replay_buffer.h"
#include "core/util/rng.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

class QLearningAlgorithm final : public Algorithm {
 public:
  QLearningAlgorithm(const AlgorithmSetup& setup, std::unique_ptr<QLearner> learner)
      : setup_(setup), schedule_(setup.exploration), learner_(std::move(learner)) {
    const Rng root(setup.seed);
    sample_rng_ = root.Fork(1);
    explore_rng_ = root.Fork(2);
  }

  const std::vector<LearnerMetric>& metrics() const override { return learner_->metrics(); }

  std::vector<std::pair<std::string, double>> CollectionFields(int64_t t_env) const override {
    return {{"epsilon", schedule_.At(t_env)}};
  }

  absl::Status PrepareTraining() override {
    if (buffer_ != nullptr) return absl::OkStatus();
    try {
      buffer_ = std::make_unique<ReplayBuffer>(setup_.learner.buffer_size, setup_.spec);
    } catch (const std::bad_alloc&) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "out of memory for the replay buffer (",
          ReplayBuffer::Bytes(setup_.learner.buffer_size, setup_.spec) >> 20, " MiB)"));
    }
    return absl::OkStatus();
  }

  void ReleaseTraining() override { buffer_.reset(); }

  absl::StatusOr<IterationResult> Iterate(EpisodeRunner& runner,
                                          const IterationContext& context) override {
    RETURN_IF_ERROR(PrepareTraining());
    // One-episode staging records, one per training environment, in the buffer's layout.
    while (static_cast<int>(records_.size()) < runner.size()) {
      records_.push_back(ReplayBuffer::NewEpisode(setup_.spec));
    }
    IterationResult result;
    ASSIGN_OR_RETURN(result.episodes,
                     runner.Run(*context.policy, context.behaviour, schedule_.At(context.t_env),
                                explore_rng_, &records_));
    int64_t episode = context.episode;
    for (size_t i = 0; i < result.episodes.size(); ++i) {
      buffer_->Insert(records_[i], result.episodes[i].length);
      ++episode;
    }
    if (buffer_->CanSample(setup_.learner.batch_size)) {
      buffer_->Sample(setup_.learner.batch_size, sample_rng_, &batch_);
      const LearnerStats stats = learner_->Train(batch_, context.pruning_weight);
      result.learner_steps = 1;
      for (const auto& [key, value] : stats.metrics) result.metric_sums.push_back(value);
    }
    if (episode - last_target_update_episode_ >= setup_.learner.target_update_interval_episodes) {
      learner_->UpdateTargets();
      last_target_update_episode_ = episode;
    }
    return result;
  }

  std::shared_ptr<const Policy> Snapshot() const override { return learner_->Snapshot(); }
  int64_t train_steps() const override { return learner_->train_steps(); }

  void Save(bool include_data, nn::TensorArchive* a) const override {
    learner_->Save(a);
    a->PutInt("last_target_update_episode", last_target_update_episode_);
    a->PutRngState("rng.sample", sample_rng_.state());
    a->PutRngState("rng.explore", explore_rng_.state());
    const bool replay = include_data && buffer_ != nullptr;
    a->PutInt("replay.included", replay ? 1 : 0);
    if (replay) buffer_->Save("replay", a);
  }

  absl::Status Load(const nn::TensorArchive& a, bool load_data) override {
    RETURN_IF_ERROR(learner_->Load(a));
    ASSIGN_OR_RETURN(last_target_update_episode_, a.GetInt("last_target_update_episode"));
    ASSIGN_OR_RETURN(auto sample, a.GetRngState("rng.sample"));
    ASSIGN_OR_RETURN(auto explore, a.GetRngState("rng.explore"));
    sample_rng_.set_state(sample);
    explore_rng_.set_state(explore);
    // Without the replay buffer the run refills it and continues statistically (design 6).
    buffer_.reset();
    ASSIGN_OR_RETURN(int64_t replay, a.GetInt("replay.included"));
    if (replay != 0 && load_data) {
      RETURN_IF_ERROR(PrepareTraining());
      RETURN_IF_ERROR(buffer_->Load("replay", a));
    }
    return absl::OkStatus();
  }

 private:
  const AlgorithmSetup setup_;
  const EpsilonSchedule schedule_;
  std::unique_ptr<QLearner> learner_;
  std::unique_ptr<ReplayBuffer> buffer_;  // only while the run can train
  std::vector<EpisodeBatch> records_;
  EpisodeBatch batch_;
  Rng sample_rng_, explore_rng_;
  int64_t last_target_update_episode_ = 0;
};

absl::StatusOr<std::unique_ptr<Algorithm>> CreateQLearning(const AlgorithmSetup& setup) {
  ASSIGN_OR_RETURN(auto learner, QLearner::Create(setup.agent, setup.mixer, setup.learner,
                                                  setup.pruning, setup.spec, setup.seed));
  return std::unique_ptr<Algorithm>(new QLearningAlgorithm(setup, std::move(learner)));
}

AlgorithmMemory EstimateQLearningMemory(const AlgorithmSetup& s) {
  AlgorithmMemory m;
  const EnvironmentSpec& spec = s.spec;
  m.data_bytes = ReplayBuffer::Bytes(s.learner.buffer_size, spec);
  // The learner's tape over a sampled batch, for the online and the target networks: per (episode,
  // step, agent) row the GRU (about 12 hidden-sized values with its gates), the advice (per head
  // q, k, v and the scores) and the inputs; per (episode, step) the mixer's hypernetwork outputs.
  const double rows = static_cast<double>(s.learner.batch_size) * (spec.episode_limit + 1);
  const double h = s.agent.hidden_dim, e = s.agent.attention_embed_dim,
               heads = s.agent.attention_heads, n = spec.n_agents;
  const double per_agent = 12 * h + heads * (3 * e + n) + 2 * (spec.obs_size + spec.n_actions + n);
  // The mixer's own estimates (core/mixers/registry.h); a config that does not resolve has been
  // rejected by validation before any estimate is asked for, and counts no mixer here.
  const MixerType* mixer = FindMixerType(s.mixer.name);
  const auto mixer_params = ResolveMixerParams(s.mixer);
  const auto mixer_estimate = [&](const auto& fn) {
    return mixer != nullptr && mixer_params.ok() && fn ? fn(*mixer_params, spec) : 0.0;
  };
  const double per_step = mixer != nullptr ? mixer_estimate(mixer->activations_per_row) : 0.0;
  m.batch_bytes = static_cast<int64_t>(2 * rows * (n * per_agent + per_step) * sizeof(float));
  // Weights, gradients, two Adam moments, the target copy and the acting snapshot: six copies.
  const double in = spec.obs_size + spec.n_actions + n;
  const double agent_params = in * h + 3 * 2 * h * h + h * (spec.n_actions + 1) +
                              heads * 3 * h * e + heads * e * h;
  const double mixer_count = mixer != nullptr ? mixer_estimate(mixer->parameter_count) : 0.0;
  m.parameter_bytes = static_cast<int64_t>(6 * (agent_params + mixer_count) * sizeof(float));
  return m;
}

}  // namespace

CADP_REGISTER_ALGORITHM(q_learner,
                        AlgorithmType{.name = "q_learner",
                                      .description = "value-decomposition Q-learning (IQL, VDN, "
                                                     "QMIX, QPLEX) from episode replay, with "
                                                     "CADP's pruning loss for CADP agents",
                                      .create = CreateQLearning,
                                      .estimate_memory = EstimateQLearningMemory})

}  // namespace cadp
