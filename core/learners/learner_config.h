// LearnerConfig and PruningConfig: the learners' hyperparameters (RunConfig.learner and
// RunConfig.pruning; defaults as the CADP authors' QMIX_CADP config, cadp-reference section 5.2),
// with the sections of the max_q_learner (Weighted QMIX, learner.wqmix.*) and the qtran_learner
// (QTRAN-base, learner.qtran.*) and MAPPO (learner.ppo.*), which only those algorithms read.
#ifndef CADP_CORE_LEARNERS_LEARNER_CONFIG_H_
#define CADP_CORE_LEARNERS_LEARNER_CONFIG_H_

#include <cstdint>
#include <string>

namespace cadp {

enum class OptimizerKind { kAdam, kRmsProp };

enum class PruningNormalization {
  // The authors' code: (1/(K N^2)) sum_k sum_i -log(c^k_ii + 1e-8) per valid transition.
  kMeanEntries,
  // The paper's sum_i KL(e_i || c_i): (1/K) sum_k sum_i -log(c^k_ii + 1e-8).
  kSumAgents,
};

// Weighted QMIX's weighting w of the QMIX loss (Rashid et al., 2020; oxwhirl/wqmix's
// hysteretic_qmix: true is optimistic).
enum class WqmixWeighting {
  kOptimistic,  // OW-QMIX: w = 1 where Q_tot < y, else alpha
  kCentral,     // CW-QMIX: w = 1 where u is the greedy joint action or y > Q-hat*(s, u-hat)
};

// The max_q_learner's own fields (learner.wqmix.*; defaults: oxwhirl/wqmix's cw_qmix.yaml, with
// the paper's SMAC alpha for CW-QMIX; the ow_qmix preset sets OPTIMISTIC and 0.5).
struct WqmixConfig {
  WqmixWeighting weighting = WqmixWeighting::kCentral;
  double alpha = 0.75;             // the weight of the down-weighted transitions (wqmix's w)
  double qmix_loss_coef = 1.0;     // wqmix's qmix_loss
  double central_loss_coef = 1.0;  // wqmix's central_loss
  int central_embed_dim = 256;  // the feed-forward Q-hat* mixer's width (central_mixing_embed_dim)
  int central_hidden_dim = 64;  // the central RNN agent's GRU width (central_rnn_hidden_dim)
};

// QTRAN's joint network size (PyMARL's network_size).
enum class QtranNetworkSize {
  kSmall,  // Q and V: two hidden layers of embed_dim
  kBig,    // three
};

// The qtran_learner's own fields (learner.qtran.*; defaults: PyMARL's qtran.yaml).
struct QtranConfig {
  double lambda_opt = 1.0;   // weight of L_opt (PyMARL's opt_loss)
  double lambda_nopt = 0.1;  // weight of L_nopt (PyMARL's nopt_min_loss)
  int embed_dim = 64;        // Q_jt's and V_jt's width (PyMARL's mixing_embed_dim)
  QtranNetworkSize network_size = QtranNetworkSize::kSmall;
};

// The mappo learner's own fields (learner.ppo.*; defaults: marlbenchmark/on-policy's config.py
// and its SMAC scripts, baselines-vd-pg 1.9-1.10; the rollout's environments are
// runner.parallel_envs, the actor's lr learner.lr, gamma learner.gamma, the gradient clip
// learner.grad_norm_clip, each network's own).
struct PpoConfig {
  int rollout_length = 400;         // episode_length: steps per environment per rollout
  int epochs = 15;                  // ppo_epoch
  int num_mini_batch = 1;           // minibatches per epoch
  double clip = 0.2;                // clip_param: the ratio's clip and the value clip
  double entropy_coef = 0.01;
  double value_loss_coef = 1.0;
  double huber_delta = 10.0;
  double critic_lr = 5e-4;
  double adam_eps = 1e-5;           // opti_eps, both Adams
  double gae_lambda = 0.95;
  int chunk_length = 10;            // data_chunk_length: the recurrent training's sequences
  bool agent_specific_state = true;  // the critic reads AS = [state, obs_i, id] (else [state, id])
  bool death_mask = true;           // use_mustalive: a dead agent's critic input is its id alone
  bool value_active_masks = false;  // the SMAC scripts' --use_value_active_masks turns it off
  bool policy_active_masks = true;  // dead agents' steps leave the policy loss and entropy
};

struct LearnerConfig {
  // The training algorithm (core/algorithms' registry; PyMARL's `learner`): "q_learner" is the
  // value-decomposition Q-learner family (IQL, VDN, QMIX, QPLEX, with or without CADP);
  // "max_q_learner" Weighted QMIX (OW-QMIX, CW-QMIX); "qtran_learner" QTRAN-base.
  std::string name = "q_learner";
  OptimizerKind optimizer = OptimizerKind::kAdam;
  double lr = 5e-4;
  double gamma = 0.99;
  int batch_size = 32;     // episodes per learner step
  int buffer_size = 5000;  // replay capacity in episodes
  int target_update_interval_episodes = 200;
  double grad_norm_clip = 10.0;
  bool double_q = true;
  double td_lambda = 0.0;     // 0: 1-step targets; in (0, 1]: TD(lambda) targets
  double optim_alpha = 0.99;  // RMSprop smoothing
  double optim_eps = 1e-5;    // RMSprop eps; Adam uses 1e-8 (PyTorch's default)
  // Shards of the batch per learner step (min(threads, batch_size) contiguous groups of
  // episodes, each on its own thread where the process' thread cap allows; core/util/parallel.h).
  // A step's result depends on this count and the GEMM backend, not on which threads ran it.
  // 0: resolved by Run::Create to the process' learner thread cap (QLearner::Create: one).
  int threads = 0;
  WqmixConfig wqmix;  // read by the max_q_learner only
  QtranConfig qtran;  // read by the qtran_learner only
  PpoConfig ppo;      // read by the mappo learner only
};

struct PruningConfig {
  double alpha = 0.5;
  int64_t start_t_env = 700000;  // the paper's T
  PruningNormalization normalization = PruningNormalization::kMeanEntries;
};

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_LEARNER_CONFIG_H_
