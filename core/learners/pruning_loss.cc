#include "core/learners/pruning_loss.h"

#include "core/nn/ops.h"

namespace cadp {

template <typename T>
PruningTerm<T> PruningLoss(nn::Var<T> confidence, nn::Index steps, int heads, int n_agents,
                           const nn::Matrix<T>& step_mask, PruningNormalization normalization,
                           std::vector<int>* diag_idx) {
  const nn::Index K = heads, N = n_agents, rows = steps * K * N;
  diag_idx->resize(static_cast<size_t>(confidence.rows()));
  for (size_t r = 0; r < diag_idx->size(); ++r) (*diag_idx)[r] = static_cast<int>(r % N);
  nn::Var<T> diag = nn::SliceRows(nn::GatherCols(confidence, *diag_idx), 0, rows);
  nn::Var<T> per_step =
      nn::SumCols(nn::Reshape(nn::Log(nn::AddScalar(diag, T(1e-8))), steps, K * N));
  const double norm = normalization == PruningNormalization::kMeanEntries
                          ? 1.0 / static_cast<double>(K * N * N)
                          : 1.0 / static_cast<double>(K);
  PruningTerm<T> out;
  out.loss = nn::Scale(nn::MaskedMean(per_step, step_mask), static_cast<T>(-norm));
  const nn::Matrix<T>& dv = diag.value();
  double sum = 0, count = 0;
  for (nn::Index s = 0; s < steps; ++s) {
    if (step_mask(s, 0) == T(0)) continue;
    for (nn::Index k = 0; k < K * N; ++k) sum += static_cast<double>(dv(s * K * N + k, 0));
    count += static_cast<double>(K * N);
  }
  out.self_confidence = count > 0 ? sum / count : 1.0;
  return out;
}

template PruningTerm<float> PruningLoss(nn::Var<float>, nn::Index, int, int,
                                        const nn::Matrix<float>&, PruningNormalization,
                                        std::vector<int>*);
template PruningTerm<double> PruningLoss(nn::Var<double>, nn::Index, int, int,
                                         const nn::Matrix<double>&, PruningNormalization,
                                         std::vector<int>*);

}  // namespace cadp
