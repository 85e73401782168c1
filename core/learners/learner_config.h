// LearnerConfig and PruningConfig: the Q-learner's hyperparameters (RunConfig.learner and
// RunConfig.pruning; defaults as the CADP authors' QMIX_CADP config, cadp-reference section 5.2).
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

struct LearnerConfig {
  // The training algorithm (core/algorithms' registry; PyMARL's `learner`): "q_learner" is the
  // value-decomposition Q-learner family (IQL, VDN, QMIX, QPLEX, with or without CADP).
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
};

struct PruningConfig {
  double alpha = 0.5;
  int64_t start_t_env = 700000;  // the paper's T
  PruningNormalization normalization = PruningNormalization::kMeanEntries;
};

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_LEARNER_CONFIG_H_
