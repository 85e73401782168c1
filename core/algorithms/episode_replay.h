// EpisodeReplay<Learner>: PyMARL's run.py around a value-based learner, as an Algorithm. The
// data-collection strategy of the Q-learner family (q_learner, max_q_learner, qtran_learner):
// each iteration plays one episode per training environment with the epsilon-greedy behaviour
// policy (epsilon from exploration.*, linear in t_env), inserts them into the replay buffer,
// takes one learner step once the buffer holds a batch, and updates the target networks every
// learner.target_update_interval_episodes episodes.
//
// A Learner provides Train(batch, pruning_weight) (returning stats whose `metrics` are the
// values of metrics() in order), metrics(), UpdateTargets(), Snapshot(), train_steps(),
// Save(archive) and Load(archive), as QLearner does.
//
// Checkpoint entries (names as the Run wrote them before the Algorithm seam, so older checkpoints
// load): the learner's "learner.*", last_target_update_episode, rng.sample and rng.explore, and
// replay.included with the buffer under "replay.".
//
// Thread-safety: as Algorithm (one thread at a time).
//
// Example (q_learning.cc):
//   ASSIGN_OR_RETURN(auto learner, QLearner::Create(...));
//   return std::unique_ptr<Algorithm>(new EpisodeReplay<QLearner>(setup, std::move(learner)));
#ifndef CADP_CORE_ALGORITHMS_EPISODE_REPLAY_H_
#define CADP_CORE_ALGORITHMS_EPISODE_REPLAY_H_

#include <memory>
#include <new>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/algorithms/algorithm.h"
#include "core/envs/episode_batch.h"
#include "core/mixers/registry.h"
#include "core/rollout/replay_buffer.h"
#include "core/util/rng.h"
#include "core/util/status_macros.h"

namespace cadp {

template <typename Learner>
class EpisodeReplay final : public Algorithm {
 public:
  EpisodeReplay(const AlgorithmSetup& setup, std::unique_ptr<Learner> learner)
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
      const auto stats = learner_->Train(batch_, context.pruning_weight);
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
  std::unique_ptr<Learner> learner_;
  std::unique_ptr<ReplayBuffer> buffer_;  // only while the run can train
  std::vector<EpisodeBatch> records_;
  EpisodeBatch batch_;
  Rng sample_rng_, explore_rng_;
  int64_t last_target_update_episode_ = 0;
};

// Parts of the replay algorithms' memory estimates (AlgorithmType::estimate_memory).
struct ReplayMemoryTerms {
  // Batch rows: (episode, slot) pairs of one sampled batch, episode_limit + 1 slots each.
  double rows = 0;
  // Floats of one agent network's activations per (episode, slot, agent) row on the learner's
  // tape: the GRU (about 12 hidden-sized values with its gates), the advice (per head q, k, v and
  // the scores) and the inputs.
  double agent_activations = 0;
  // One agent network's parameters.
  double agent_parameters = 0;
};

// The terms for `agent` (for a central agent of another width, pass its config).
ReplayMemoryTerms EstimateReplayTerms(const AgentConfig& agent, const LearnerConfig& learner,
                                      const EnvironmentSpec& spec);

// The registered mixer's estimate (parameter_count or activations_per_row) for the setup's mixer,
// 0 when it names none that resolves (validation has refused such a config before).
double EstimateMixer(const MixerConfig& mixer, const EnvironmentSpec& spec, bool parameters);

}  // namespace cadp

#endif  // CADP_CORE_ALGORITHMS_EPISODE_REPLAY_H_
