// PpoLearner: MAPPO's update (marlbenchmark/on-policy's R_MAPPO trainer, baselines-vd-pg 1.5-1.8)
// over one on-policy Rollout, with the CADP pruning loss for a CADP-PG actor (cadp-reference 2.2).
//
// A Rollout is on-policy's shared buffer: E environments stepped L times whatever the episode
// boundaries, time-major rows (t*E + e)*N + i, slot L being the next rollout's first. Train:
//   1. returns and advantages: GAE per (environment, agent) over de-normalised values, no bootstrap
//      through a step that ended an episode (on-policy's default: a time-out is terminal too);
//      advantages normalised once over the active entries (mean, population std + 1e-5);
//   2. `epochs` passes, each over a random permutation of the chunks cut into `num_mini_batch`
//      minibatches. A chunk is up to chunk_length consecutive steps of one environment with all
//      its N agents, so the advice always groups the agents of one environment at one step (the
//      authors' minibatches mix them: cadp-reference 6, item 10), and it never crosses an episode
//      start: each episode's steps are cut from its first step, the last piece padded (on-policy
//      cuts the series every L steps and zeroes the GRU inside a chunk at an episode start; the
//      gradient is the same sum over the same steps, cut at other places). Each chunk starts from
//      the hidden states stored at collection (stale, as on-policy's).
//   3. per minibatch: the actor's step on
//        L_pi = -sum M min(rho A, clip(rho, 1-eps, 1+eps) A) / sum M
//               - entropy_coef * sum M H(pi) / sum M  (+ pruning_weight * L_prune for CADP)
//      (M the active mask: alive agents at real steps), logits of unavailable actions at -1e10;
//      then ValueNorm's update on the minibatch's returns and the critic's step on
//        L_V = value_loss_coef * sum W max(huber(R~ - v), huber(R~ - v_clip)) / sum W
//      (R~ the normalised return, v_clip = v_old + clip(v - v_old, -eps, eps), W every real step
//      unless value_active_masks), each network's gradient clipped to grad_norm_clip on its own,
//      each with its own Adam (eps adam_eps).
// The pruning loss is the value-based learners' (q_learner.h) over the minibatch's real steps:
// the authors' CADP-PG code adds 0.5 * KL(e_i || c_i), the preset sets pruning.alpha to 0.5.
//
// T = float for training; double for the PyTorch oracle. Not thread-safe (one learner thread).
//
// Example:
//   ASSIGN_OR_RETURN(auto learner, PpoLearner::Create(agent, learner, pruning, spec, seed));
//   PpoStats stats = learner->Train(rollout, pruning_weight, shuffle_rng);
#ifndef CADP_CORE_LEARNERS_PPO_LEARNER_H_
#define CADP_CORE_LEARNERS_PPO_LEARNER_H_

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/agents/agent_network.h"
#include "core/agents/critic_inputs.h"
#include "core/agents/critic_network.h"
#include "core/agents/policy.h"
#include "core/envs/spec.h"
#include "core/learners/advantages.h"
#include "core/learners/learner_config.h"
#include "core/learners/learner_metric.h"
#include "core/nn/optim.h"
#include "core/nn/serialize.h"
#include "core/nn/tape.h"
#include "core/util/rng.h"

namespace cadp {

// One on-policy rollout of E environments and L steps (slots 0..L; slot L holds only the inputs,
// hidden states and value the next rollout starts from).
struct Rollout {
  int envs = 0, steps = 0, n_agents = 0, n_actions = 0;
  int actor_inputs = 0, critic_inputs = 0, hidden = 0;

  std::vector<float> actor_x;     // [(L+1)*E*N, actor_inputs], BuildStepInputs' rows
  std::vector<float> critic_x;    // [(L+1)*E*N, critic_inputs], BuildCriticStepInputs' rows
  std::vector<uint8_t> avail;     // [(L+1)*E*N, A]
  std::vector<float> actor_h;     // [(L+1)*E*N, H]: the actor's state before slot t (0 at a start)
  std::vector<float> critic_h;    // [(L+1)*E*N, H]: the critic's
  std::vector<float> values;      // [(L+1)*E*N]: the critic's normalised outputs
  std::vector<int32_t> actions;   // [L*E*N]
  std::vector<float> log_probs;   // [L*E*N]: log pi_old(a)
  std::vector<float> rewards;     // [L*E]: the team reward of step t
  std::vector<float> next_masks;  // [L*E]: 0 when step t ended the episode
  std::vector<uint8_t> starts;    // [L*E]: 1 when slot t is an episode's first

  // Sizes every vector for these dimensions (values zeroed).
  void Resize(int envs, int steps, int n_agents, int n_actions, int actor_inputs,
              int critic_inputs, int hidden);
  size_t row(int t, int e, int i) const {
    return (static_cast<size_t>(t) * envs + e) * n_agents + i;
  }
  // Bytes of a rollout of these dimensions (the memory estimate).
  static int64_t Bytes(int envs, int steps, int n_agents, int n_actions, int actor_inputs,
                       int critic_inputs, int hidden);
};

// One minibatch of chunks, time-major rows (t*G + g)*N + i over chunk_length steps of G chunks;
// padded steps have every mask 0 (and all actions available).
template <typename T>
struct PpoMinibatch {
  nn::Index steps = 0, chunks = 0;
  nn::Matrix<T> actor_x, critic_x;   // [steps*G*N, in]
  nn::Matrix<T> actor_h0, critic_h0; // [G*N, H]
  nn::Matrix<T> avail_penalty;       // [steps*G*N, A]: 0 available, -1e10 not
  std::vector<int> actions;          // [steps*G*N]
  nn::Matrix<T> old_log_probs, old_values, returns, advantages;  // [steps*G*N, 1]
  nn::Matrix<T> policy_mask, value_mask;                        // [steps*G*N, 1]
  nn::Matrix<T> step_mask;           // [steps*G, 1]: 1 at real steps (the pruning loss)
};

// What one Train call reports: each metric is the mean over its minibatch steps.
struct PpoStats {
  double policy_loss = 0, value_loss = 0, entropy = 0, ratio = 0, approx_kl = 0;
  double clip_fraction = 0, actor_grad_norm = 0, critic_grad_norm = 0;
  double pruning_loss = 0, self_confidence = 1;
  int minibatches = 0;
  int64_t train_steps = 0;
  // metrics()' values in order.
  std::vector<std::pair<std::string, double>> metrics;
};

template <typename T>
class BasicPpoLearner {
 public:
  // INVALID_ARGUMENT for an inconsistent configuration (naming the field).
  static absl::StatusOr<std::unique_ptr<BasicPpoLearner>> Create(const AgentConfig& agent,
                                                                 const LearnerConfig& learner,
                                                                 const PruningConfig& pruning,
                                                                 const EnvironmentSpec& spec,
                                                                 uint64_t seed);
  BasicPpoLearner(const BasicPpoLearner&) = delete;
  BasicPpoLearner& operator=(const BasicPpoLearner&) = delete;

  // The whole update on `rollout` (steps 1-3 above); `rng` shuffles the chunks.
  PpoStats Train(const Rollout& rollout, double pruning_weight, Rng& rng);

  // Step 1 alone: returns [L*E*N] (raw units) and normalised advantages [L*E*N].
  void ComputeReturns(const Rollout& rollout, std::vector<double>* returns,
                      std::vector<double>* advantages) const;
  // The chunks of `rollout` (environment, first step, length), in order.
  struct Chunk {
    int env, start, length;
  };
  std::vector<Chunk> CutChunks(const Rollout& rollout) const;
  // Gathers `chunks` into a minibatch.
  void Gather(const Rollout& rollout, const std::vector<double>& returns,
              const std::vector<double>& advantages, const std::vector<Chunk>& chunks,
              PpoMinibatch<T>* mb) const;
  // One minibatch: ValueNorm's update on its returns, both losses and their gradients, left in
  // the parameters' grad (zeroed first), unclipped; no optimizer step. For Train and the oracle.
  PpoStats ComputeGradients(const PpoMinibatch<T>& mb, double pruning_weight);

  // The scalars Train reports, in order: policy_loss, value_loss, entropy, ratio, approx_kl,
  // clip_fraction, actor_grad_norm, critic_grad_norm, and for CADP pruning_loss, self_confidence.
  const std::vector<LearnerMetric>& metrics() const { return metrics_; }
  int64_t train_steps() const { return train_steps_; }
  // The critic's step for `rows` agent rows at collection: x [rows, critic inputs], h_in
  // [rows, H] -> values [rows] (normalised), h_out [rows, H] (may alias h_in; left as h_in's
  // values for a non-recurrent critic). No gradient.
  void CriticStep(const float* x, int rows, const float* h_in, float* values, float* h_out);
  int critic_input_size() const { return critic_->input_size(); }
  // The acting policy (logits) of the current actor weights.
  std::shared_ptr<const Policy> Snapshot() const;

  AgentNetwork<T>& actor() { return *actor_; }
  CriticNetwork<T>& critic() { return *critic_; }
  const ValueNorm& value_norm() const { return value_norm_; }
  CriticInput critic_input() const { return critic_input_; }
  const nn::ParameterList<T>& actor_parameters() const { return actor_params_; }
  const nn::ParameterList<T>& critic_parameters() const { return critic_params_; }

  // Weights ("learner.actor.*", "learner.critic.*"), both Adams, ValueNorm and the step count.
  void Save(nn::TensorArchive* archive) const;
  absl::Status Load(const nn::TensorArchive& archive);

 private:
  BasicPpoLearner() = default;

  AgentConfig agent_config_;
  LearnerConfig config_;
  PruningConfig pruning_;
  EnvironmentSpec spec_;
  CriticInput critic_input_ = CriticInput::kAgentSpecific;
  std::unique_ptr<AgentNetwork<T>> actor_;
  std::unique_ptr<CriticNetwork<T>> critic_;
  nn::ParameterList<T> actor_params_, critic_params_;
  std::unique_ptr<nn::Adam<T>> actor_adam_, critic_adam_;
  ValueNorm value_norm_;
  std::vector<LearnerMetric> metrics_;
  int64_t train_steps_ = 0;
  nn::Tape<T> tape_, critic_tape_;
  nn::Matrix<T> critic_x_, critic_h_;  // CriticStep's inputs
  std::vector<int> diag_idx_;
};

using PpoLearner = BasicPpoLearner<float>;

extern template class BasicPpoLearner<float>;
extern template class BasicPpoLearner<double>;

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_PPO_LEARNER_H_
