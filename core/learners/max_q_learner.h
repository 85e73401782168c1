// MaxQLearner: Weighted QMIX, OW-QMIX and CW-QMIX (Rashid et al., 2020), as oxwhirl/wqmix's
// max_q_learner (baselines-vd-pg.md section 2).
//
// Four trained networks, one optimizer over all of them:
//   - the QMIX agent (the acting policy, AgentConfig: PyMARL's RNN agent) and the Q_tot mixer
//     (mixer.name: qmix or vdn), Q_tot(s, u) = mixer(Q_1(u_1), ..., Q_N(u_N), s);
//   - the central agent, a separate RNN agent on the same inputs (obs, last action, agent id;
//     GRU width learner.wqmix.central_hidden_dim), and the unrestricted feed-forward mixer
//     (core/mixers/feedforward.h, width learner.wqmix.central_embed_dim):
//     Q-hat*(s, u) = ff(q-hat_1(u_1), ..., q-hat_N(u_N), s).
// Target copies of the central agent and mixer only (hard-updated by UpdateTargets); wqmix also
// keeps target copies of the QMIX networks that no loss reads.
//
// One Train call is one gradient step on a batch of episodes (rows time-major, as QLearner):
//   - u-hat_t = per-agent argmax of the online QMIX agent over the available actions, every slot
//     (double Q; wqmix has no other mode, so learner.double_q must be set);
//   - y_t = r_t + gamma (1 - terminated_t) Q-hat*^-(s_{t+1}, u-hat_{t+1}), the target central
//     networks at the QMIX greedy actions (TD(lambda) with learner.td_lambda > 0, as QLearner);
//   - L_* = sum mask (Q-hat*(s_t, u_t) - y_t)^2 / sum mask (online central networks);
//   - w_t = 1 or alpha: OW (optimistic): 1 where Q_tot(s_t, u_t) < y_t; CW (central): 1 where u_t
//     equals u-hat_t for every agent or y_t > Q-hat*^-(s_t, u-hat_t) (the target central
//     networks, as wqmix's code; the paper writes Q-hat*);
//   - L_w = sum mask w (Q_tot(s_t, u_t) - y_t)^2 / sum mask, with w and y constants;
//   - loss = qmix_loss_coef L_w + central_loss_coef L_*; zero grad, backward, clip the global
//     norm, step.
// The step runs on the calling thread (learner.threads is not read).
//
// Thread-safety: external synchronization required; Snapshot() returns an immutable Policy (the
// QMIX agent, which is what acts) that any thread may use.
//
// Example:
//   ASSIGN_OR_RETURN(auto learner, MaxQLearner::Create(agent, mixer, learner_config, spec, 1));
//   MaxQStats stats = learner->Train(batch);
//   if (episodes % 200 == 0) learner->UpdateTargets();
#ifndef CADP_CORE_LEARNERS_MAX_Q_LEARNER_H_
#define CADP_CORE_LEARNERS_MAX_Q_LEARNER_H_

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
#include "core/mixers/feedforward.h"
#include "core/mixers/mixer.h"
#include "core/mixers/mixer_config.h"
#include "core/nn/optim.h"
#include "core/nn/serialize.h"
#include "core/nn/tape.h"

namespace cadp {

// What one step reports (means over the batch's valid transitions).
struct MaxQStats {
  double loss = 0;                  // qmix_loss_coef * qmix_loss + central_loss_coef * central_loss
  double qmix_loss = 0;             // L_w, the weighted QMIX loss
  double central_loss = 0;          // L_*, Q-hat*'s TD loss
  double grad_norm = 0;             // global gradient norm before clipping
  double td_error_abs = 0;          // mean |Q_tot - y|
  double q_taken_mean = 0;          // mean Q_tot(s, u)
  double central_q_taken_mean = 0;  // mean Q-hat*(s, u)
  double target_mean = 0;           // mean y
  double weight_mean = 0;           // mean w (wqmix's w_to_use, over valid transitions only)
  int64_t train_steps = 0;          // learner steps so far, this one included
  // The logged scalars by key, in the order of metrics() (Train fills it).
  std::vector<std::pair<std::string, double>> metrics;
};

// T = float for training; double for gradient checks and the PyTorch oracle. metrics(),
// parameters(), target_parameters(), train_steps(), UpdateTargets(), Snapshot(), Save() and
// Load() are LearnerNetworks' (core/learners/learner_networks.h): the networks are "agent",
// "mixer" (no targets), "central_agent" and "central_mixer" (with targets, which UpdateTargets
// copies), the acting agent is the QMIX agent, and the checkpoint entries are learner.agent,
// learner.mixer, learner.central_agent, learner.central_mixer, learner.target_central_agent,
// learner.target_central_mixer.
template <typename T>
class BasicMaxQLearner : public LearnerNetworks<T> {
 public:
  // INVALID_ARGUMENT (naming the field) for a CADP agent, a mixer other than qmix or vdn,
  // double_q off, or learner.wqmix.* out of range.
  static absl::StatusOr<std::unique_ptr<BasicMaxQLearner>> Create(const AgentConfig& agent,
                                                                  const MixerConfig& mixer,
                                                                  const LearnerConfig& learner,
                                                                  const EnvironmentSpec& spec,
                                                                  uint64_t seed);
  // The checks of Create without building anything.
  static absl::Status Validate(const AgentConfig& agent, const MixerConfig& mixer,
                               const LearnerConfig& learner, const EnvironmentSpec& spec);
  BasicMaxQLearner(const BasicMaxQLearner&) = delete;
  BasicMaxQLearner& operator=(const BasicMaxQLearner&) = delete;

  // One gradient step (pruning_weight is not read: there is no CADP agent). The batch must match
  // the environment spec (a programming error otherwise: aborts).
  MaxQStats Train(const EpisodeBatch& batch, double pruning_weight = 0);
  // The loss and its gradients (left in the parameters' grad), without clipping or stepping.
  MaxQStats ComputeGradients(const EpisodeBatch& batch);

  // Q_tot and Q-hat* of the batch's taken actions under the online networks, [B*T] episode-major
  // (row b*T + t; padding included). No gradient; for tests and tools.
  std::vector<double> MixedQValues(const EpisodeBatch& batch);
  std::vector<double> CentralQValues(const EpisodeBatch& batch);

  // metrics(): loss, qmix_loss, central_loss, grad_norm, q_taken_mean, central_q_taken_mean,
  // target_mean, weight_mean.

 private:
  BasicMaxQLearner() = default;
  // On tape_, for the batch in data_: Q_tot [T*B, 1] of the taken actions (and the QMIX agents'
  // Q-values of every slot into *q_values unless null), and Q-hat* of the taken actions.
  nn::Var<T> QTotTaken(nn::Var<T>* q_values);
  nn::Var<T> CentralTaken();
  // The batch's taken-action Q_tot or Q-hat*, episode-major, without gradient.
  std::vector<double> TakenValues(const EpisodeBatch& batch, bool central);

  AgentConfig agent_config_, central_config_;
  LearnerConfig config_;
  EnvironmentSpec spec_;
  std::unique_ptr<AgentNetwork<T>> agent_, central_agent_, target_central_agent_;
  std::unique_ptr<Mixer<T>> mixer_;
  std::unique_ptr<FeedForwardMixer<T>> central_mixer_, target_central_mixer_;
  using LearnerNetworks<T>::params_;
  using LearnerNetworks<T>::train_steps_;

  // Per-step buffers, reused.
  nn::Tape<T> tape_, target_tape_;
  LearnerBatch<T> data_;
  nn::Matrix<T> h0_, central_h0_, y_, weights_, next_utilities_, greedy_utilities_;
  nn::Matrix<T> target_next_, target_greedy_;
  MixScratch<T> mix_scratch_;
  std::vector<int> greedy_, next_greedy_;
};

using MaxQLearner = BasicMaxQLearner<float>;

extern template class BasicMaxQLearner<float>;
extern template class BasicMaxQLearner<double>;

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_MAX_Q_LEARNER_H_
