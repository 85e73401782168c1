// CADP's pruning loss (cadp-reference 2.1 and 2.2), shared by every learner of a CADP agent:
//   L_prune = -norm * sum_s m_s sum_{k,i} log(c^k_ii + 1e-8) / sum_s m_s
// over the steps s of a pass (an (episode, slot) or (chunk, step) row with N agents), norm
// 1/(K N^2) (the authors' mean over all K N^2 matrix entries) or 1/K (the paper's sum over agents
// of KL(e_i || c_i)); and the mean self-confidence c^k_ii over the masked steps, logged as
// self_confidence (1 when no step counts).
//
// Example:
//   std::vector<int> diag_idx;  // scratch, reused
//   PruningTerm<float> p = PruningLoss(out.confidence, steps, K, N, mask, normalization, &diag_idx);
//   loss = nn::Add(loss, nn::Scale(p.loss, alpha));
#ifndef CADP_CORE_LEARNERS_PRUNING_LOSS_H_
#define CADP_CORE_LEARNERS_PRUNING_LOSS_H_

#include <vector>

#include "core/learners/learner_config.h"
#include "core/nn/tape.h"

namespace cadp {

template <typename T>
struct PruningTerm {
  nn::Var<T> loss;  // [1, 1]
  double self_confidence = 1;
};

// confidence [R*K*N, N] with rows ((s*K + k)*N + i) for s < R (the first `steps` of them count);
// step_mask [steps, 1]. diag_idx is scratch (resized).
template <typename T>
PruningTerm<T> PruningLoss(nn::Var<T> confidence, nn::Index steps, int heads, int n_agents,
                           const nn::Matrix<T>& step_mask, PruningNormalization normalization,
                           std::vector<int>* diag_idx);

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_PRUNING_LOSS_H_
