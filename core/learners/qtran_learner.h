// QtranLearner: QTRAN-base (Son et al., 2019) as PyMARL's qtran_learner with mixer qtran_base,
// qtran_arch qtran_paper (baselines-vd-pg.md section 3).
//
// Networks: PyMARL's RNN agent (the per-agent utilities Q_i, which act) and the joint network
// (core/mixers/qtran.h: Q_jt(s, h, u) over the agents' GRU states h and the joint action, and
// V_jt(s)), each with a hard-updated target copy; one optimizer over agent and joint network.
//
// One Train call is one gradient step on a batch of episodes (rows time-major, as QLearner):
//   - u-bar_t = per-agent argmax of the online Q_i over the available actions, every slot;
//   - y_t = r_t + gamma (1 - terminated_t) Q_jt^-(s_{t+1}, h^-_{t+1}, u'_{t+1}): the target joint
//     network on the target agents' GRU states, u' = u-bar (double Q) or the target agents' own
//     argmax; TD(lambda) with learner.td_lambda > 0, as QLearner;
//   - L_td = sum mask (Q_jt(s_t, h_t, u_t) - y_t)^2 / sum mask (h_t not detached: L_td also trains
//     the agents' fc1 and GRU);
//   - L_opt = sum mask (sum_i max_a Q_i(t, a) - Q_jt(s_t, h_t, u-bar_t)' + V_jt(s_t))^2 / sum mask,
//     ' = constant (the online networks, "as per the author's email" in PyMARL);
//   - L_nopt = sum mask min(sum_i Q_i(t, u_i,t) - Q_jt(s_t, h_t, u_t)' + V_jt(s_t), 0)^2 / sum
//   mask;
//   - loss = L_td + lambda_opt L_opt + lambda_nopt L_nopt (learner.qtran.*); zero grad, backward,
//     clip the global norm, step.
// The step runs on the calling thread (learner.threads is not read).
//
// Thread-safety: external synchronization required; Snapshot() returns an immutable Policy (the
// agent) that any thread may use.
//
// Example:
//   ASSIGN_OR_RETURN(auto learner, QtranLearner::Create(agent, learner_config, spec, 1));
//   QtranStats stats = learner->Train(batch);
//   if (episodes % 200 == 0) learner->UpdateTargets();
#ifndef CADP_CORE_LEARNERS_QTRAN_LEARNER_H_
#define CADP_CORE_LEARNERS_QTRAN_LEARNER_H_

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
#include "core/mixers/qtran.h"
#include "core/nn/optim.h"
#include "core/nn/serialize.h"
#include "core/nn/tape.h"

namespace cadp {

// What one step reports (means over the batch's valid transitions).
struct QtranStats {
  double loss = 0;          // td_loss + lambda_opt * opt_loss + lambda_nopt * nopt_loss
  double td_loss = 0;       // L_td
  double opt_loss = 0;      // L_opt
  double nopt_loss = 0;     // L_nopt
  double grad_norm = 0;     // global gradient norm before clipping
  double td_error_abs = 0;  // mean |Q_jt - y|
  double q_taken_mean = 0;  // mean Q_jt(s, h, u)
  double target_mean = 0;   // mean y
  double v_mean = 0;        // mean V_jt(s)
  int64_t train_steps = 0;  // learner steps so far, this one included
  // The logged scalars by key, in the order of metrics() (Train fills it).
  std::vector<std::pair<std::string, double>> metrics;
};

// T = float for training; double for gradient checks and the PyTorch oracle. metrics(),
// parameters(), target_parameters(), train_steps(), UpdateTargets(), Snapshot(), Save() and
// Load() are LearnerNetworks' (core/learners/learner_networks.h): the networks are "agent" and
// "mixer" (the joint network), each with a target; the agent acts.
template <typename T>
class BasicQtranLearner : public LearnerNetworks<T> {
 public:
  // INVALID_ARGUMENT (naming the field) for a CADP agent or learner.qtran.* out of range. The
  // run's mixer section is not read (the joint network is QTRAN's own).
  static absl::StatusOr<std::unique_ptr<BasicQtranLearner>> Create(const AgentConfig& agent,
                                                                   const LearnerConfig& learner,
                                                                   const EnvironmentSpec& spec,
                                                                   uint64_t seed);
  // The checks of Create without building anything.
  static absl::Status Validate(const AgentConfig& agent, const LearnerConfig& learner,
                               const EnvironmentSpec& spec);
  BasicQtranLearner(const BasicQtranLearner&) = delete;
  BasicQtranLearner& operator=(const BasicQtranLearner&) = delete;

  // One gradient step (pruning_weight is not read: there is no CADP agent).
  QtranStats Train(const EpisodeBatch& batch, double pruning_weight = 0);
  // The loss and its gradients (left in the parameters' grad), without clipping or stepping.
  QtranStats ComputeGradients(const EpisodeBatch& batch);

  // Q_jt of the batch's taken actions under the online networks, [B*T] episode-major (row
  // b*T + t; padding included). No gradient; for tests and tools.
  std::vector<double> JointQValues(const EpisodeBatch& batch);

  // metrics(): loss, td_loss, opt_loss, nopt_loss, grad_norm, q_taken_mean, target_mean, v_mean.

 private:
  BasicQtranLearner() = default;
  // One-hot rows [R*N, A] of `actions` (R*N of them).
  void OneHot(const std::vector<int>& actions, nn::Matrix<T>* out) const;

  AgentConfig agent_config_;
  LearnerConfig config_;
  EnvironmentSpec spec_;
  std::unique_ptr<AgentNetwork<T>> agent_, target_agent_;
  std::unique_ptr<QtranJointNetwork<T>> mixer_, target_mixer_;
  using LearnerNetworks<T>::params_;
  using LearnerNetworks<T>::train_steps_;

  // Per-step buffers, reused.
  nn::Tape<T> tape_, target_tape_;
  LearnerBatch<T> data_;
  nn::Matrix<T> h0_, y_, taken_onehot_, greedy_onehot_, next_onehot_, target_next_, nopt_active_;
  std::vector<int> greedy_, next_actions_;
};

using QtranLearner = BasicQtranLearner<float>;

extern template class BasicQtranLearner<float>;
extern template class BasicQtranLearner<double>;

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_QTRAN_LEARNER_H_
