// QLearner: PyMARL's value-decomposition Q-learner with CADP's pruning loss (design section 2,
// cadp-reference section 3).
//
// One Train call is one gradient step on a batch of episodes (EpisodeBatch, PyMARL's padded
// layout):
//   - the online agent unrolls over all T+1 slots (centralized forward; hidden state from zero),
//     the target agent likewise (no gradient); rows are time-major (t, episode, agent);
//   - next actions: argmax of the online Q at t+1 over the available actions (double Q; the
//     target's own argmax without double_q); Q^-_{i,t+1} = target Q at that action;
//   - Q_tot = mixer(Q_{.,t}(u_t), s_t), Q_tot^- = target_mixer(Q^-_{.,t+1}, s_{t+1}) (IQL: per
//     agent);
//   - y_t = r_t + gamma (1 - terminated_t) Q_tot^-_{t+1} (1-step), or the TD(lambda) return
//     G_t = r_t + gamma (1 - terminated_t) ((1 - lambda) Q_tot^-_{t+1} + lambda G_{t+1}) with
//     G at an episode's last valid slot = Q_tot^- there (docs/algorithms.md);
//   - L_TD = sum mask (Q_tot - y)^2 / sum mask, mask_t = filled_t and no terminal step before t
//     (padding and post-terminal steps drop out; bootstrapping only through non-terminated steps);
//   - plus pruning_weight * L_prune for CADP agents, L_prune = sum_valid P_{b,t} / N_valid with
//     P = norm * sum_k sum_i -log(c^k_ii + 1e-8), norm 1/(K N^2) (kMeanEntries, the authors' code)
//     or 1/K (kSumAgents, the paper's sum_i KL(e_i || c_i)); QPLEX gets it too (unlike the
//     authors' code, cadp-reference section 6.3), and QPLEX's attention regularizer;
//   - zero gradients, backward, clip the global gradient norm, Adam or RMSprop step.
// With learner.threads = S > 1 the batch is cut into S contiguous groups of episodes; shard s runs
// the online and target unrolls, the loss and its backward on its own replica of the networks
// (values copied from the learner's before each step), with its loss terms weighted by its share
// (valid transitions for the TD and pruning terms, episodes for QPLEX's regularizer), so that the
// gradients, summed over the shards in shard order, are the whole batch's. Every episode-level
// computation (GRU, attention, mixer, double-Q argmax, TD(lambda)) is per episode, so only the
// summation order differs from one shard: a step is bit-reproducible for a given S and backend,
// and equal to the one-shard step to rounding.
// UpdateTargets() copies agent and mixer into the target networks (the runtime calls it every
// target_update_interval_episodes episodes).
//
// Thread-safety: external synchronization required; a Run's worker thread owns the learner.
// Snapshot() returns an immutable Policy that any thread may use.
//
// Example:
//   ASSIGN_OR_RETURN(auto learner, QLearner::Create(agent, mixer, learner_config, pruning,
//                                                   spec, /*seed=*/1));
//   LearnerStats stats = learner->Train(batch, pruning_on ? pruning.alpha : 0.0);
//   if (episodes % 200 == 0) learner->UpdateTargets();
//   std::shared_ptr<const Policy> policy = learner->Snapshot();
#ifndef CADP_CORE_LEARNERS_Q_LEARNER_H_
#define CADP_CORE_LEARNERS_Q_LEARNER_H_

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/agents/agent_config.h"
#include "core/agents/agent_network.h"
#include "core/agents/policy.h"
#include "core/envs/episode_batch.h"
#include "core/envs/spec.h"
#include "core/learners/learner_batch.h"
#include "core/learners/learner_config.h"
#include "core/learners/learner_metric.h"
#include "core/learners/learner_networks.h"
#include "core/mixers/mixer.h"
#include "core/mixers/mixer_config.h"
#include "core/nn/optim.h"
#include "core/nn/serialize.h"
#include "core/nn/tape.h"

namespace cadp {

// What one learner step reports (the metrics schema's names, design section 2).
struct LearnerStats {
  double loss = 0;          // td_loss + pruning_weight * pruning_loss + the mixer's loss terms
  double td_loss = 0;       // L_TD
  double pruning_loss = 0;  // L_prune (also when pruning_weight is 0; 0 for RNN agents)
  // The mixer's own loss terms by name, in its order (QPLEX: attend_reg; else none).
  std::vector<std::pair<std::string, double>> mixer_losses;
  double grad_norm = 0;          // global gradient norm before clipping
  double td_error_abs = 0;       // sum mask |Q_tot - y| / sum mask
  double q_taken_mean = 0;       // sum mask Q_tot / sum mask (not divided by N; PyMARL divides)
  double target_mean = 0;        // sum mask y / sum mask
  double self_confidence = 0;    // mean c^k_ii over valid transitions, heads and agents (1 for RNN)
  int64_t train_steps = 0;       // learner steps so far, this one included
  // The logged scalars by key, in the order of the learner's metrics() (Train fills it).
  std::vector<std::pair<std::string, double>> metrics;
};

// T = float for training; double for gradient checks and the PyTorch oracle.
// metrics(), parameters() (agent.*, then mixer.*), target_parameters(), train_steps(),
// Snapshot() and Save() are LearnerNetworks' (core/learners/learner_networks.h); the networks
// are "agent" and "mixer", each with a target.
template <typename T>
class BasicQLearner : public LearnerNetworks<T> {
 public:
  // INVALID_ARGUMENT for an inconsistent configuration (naming the field).
  static absl::StatusOr<std::unique_ptr<BasicQLearner>> Create(
      const AgentConfig& agent, const MixerConfig& mixer, const LearnerConfig& learner,
      const PruningConfig& pruning, const EnvironmentSpec& spec, uint64_t seed);
  BasicQLearner(const BasicQLearner&) = delete;
  BasicQLearner& operator=(const BasicQLearner&) = delete;

  // One gradient step. pruning_weight = alpha while pruning, 0 otherwise. The batch must match
  // the environment spec (a programming error otherwise: aborts).
  LearnerStats Train(const EpisodeBatch& batch, double pruning_weight);
  // The loss and its gradients (left in the parameters' grad) without clipping or stepping; for
  // tests. grad_norm is the unclipped norm.
  LearnerStats ComputeGradients(const EpisodeBatch& batch, double pruning_weight);

  // Q_tot of the batch's taken actions under the current (online) networks, [B*T] episode-major
  // (row b*T + t; padding included); IQL gives sum_i Q_i. No gradient; for tests and tools.
  std::vector<double> MixedQValues(const EpisodeBatch& batch);

  // metrics(): td_loss, pruning_loss (CADP agents), grad_norm, q_taken_mean, target_mean,
  // self_confidence (CADP agents), the scalars Train reports in LearnerStats::metrics.

  // target agent and target mixer := agent and mixer (and the shards' copies).
  void UpdateTargets();
  // LearnerNetworks::Load, and the shards' targets from it.
  absl::Status Load(const nn::TensorArchive& archive);

  AgentNetwork<T>& agent() { return *agent_; }
  Mixer<T>* mixer() { return mixer_.get(); }
  const EnvironmentSpec& spec() const { return spec_; }

 private:
  BasicQLearner() = default;
  // The loss weights of one shard of a sharded step (nullptr in ComputeShard: unweighted).
  struct ShardWeights {
    double transitions = 1;  // the shard's valid transitions over the batch's
    double episodes = 1;     // the shard's episodes over the batch's
  };
  // The loss of `batch` and its gradients, left in this learner's parameters (zeroed first);
  // stats unweighted.
  LearnerStats ComputeShard(const EpisodeBatch& batch, double pruning_weight,
                            const ShardWeights* weights);
  LearnerStats ComputeSharded(const EpisodeBatch& batch, double pruning_weight);
  void PrepareBatch(const EpisodeBatch& batch);
  // The target networks' values into a replica's (shards share the learner's targets).
  void CopyTargetsTo(BasicQLearner& replica) const;
  void ComputeTargets(const EpisodeBatch& batch);
  // Q_tot of the taken actions at slots 0..T-1 (the taken Q [TB, N] itself for IQL), from the
  // online Q-values of all slots; fills QPLEX's one-hot joint action and max_a Q_i (detached).
  MixerOutput<T> MixTaken(nn::Var<T> q_all, nn::Index transitions);

  AgentConfig agent_config_;
  MixerConfig mixer_config_;
  LearnerConfig config_;
  PruningConfig pruning_;
  EnvironmentSpec spec_;
  std::unique_ptr<AgentNetwork<T>> agent_, target_agent_;
  std::unique_ptr<Mixer<T>> mixer_, target_mixer_;
  using LearnerNetworks<T>::networks_;
  using LearnerNetworks<T>::params_;
  using LearnerNetworks<T>::train_steps_;

  // Per-step buffers, reused (no allocation once warmed up for a batch shape).
  nn::Tape<T> tape_, target_tape_;
  LearnerBatch<T> data_;
  nn::Matrix<T> h0_, mask_agents_, y_, target_agent_qs_, target_tot_;
  MixScratch<T> mix_scratch_, target_mix_scratch_;
  std::vector<int> next_actions_, diag_idx_;

  // Shards 1..S-1 of a sharded step (shard 0 is this learner), and their sub-batches.
  std::vector<std::unique_ptr<BasicQLearner>> replicas_;
  std::vector<EpisodeBatch> shard_batches_;
};

using QLearner = BasicQLearner<float>;

extern template class BasicQLearner<float>;
extern template class BasicQLearner<double>;

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_Q_LEARNER_H_
