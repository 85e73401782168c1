#include "core/nn/gemm.h"

#include <Eigen/Core>
#include <atomic>
#include <mutex>

#include "core/util/logging.h"

#if CADP_HAVE_OPENBLAS
#include <cblas.h>
#endif
#if CADP_HAVE_ONEDNN
#include <omp.h>

#include "oneapi/dnnl/dnnl.h"
#endif

namespace cadp::nn {
namespace {

template <typename T>
using Strided = Eigen::Map<const Matrix<T>, 0, Eigen::OuterStride<>>;
template <typename T>
using StridedOut = Eigen::Map<Matrix<T>, 0, Eigen::OuterStride<>>;

template <typename T>
void EigenGemm(bool trans_a, bool trans_b, Index m, Index n, Index k, const T* a, Index lda,
               const T* b, Index ldb, T beta, T* c, Index ldc) {
  StridedOut<T> cm(c, m, n, Eigen::OuterStride<>(ldc));
  const Strided<T> am(a, trans_a ? k : m, trans_a ? m : k, Eigen::OuterStride<>(lda));
  const Strided<T> bm(b, trans_b ? n : k, trans_b ? k : n, Eigen::OuterStride<>(ldb));
  // Four instantiations so that Eigen sees the transpositions at compile time (it packs
  // accordingly instead of materializing a transposed copy).
  auto run = [&](const auto& x, const auto& y) {
    if (beta == T(0)) {
      cm.noalias() = x * y;
    } else {
      cm.noalias() += x * y;
    }
  };
  if (!trans_a && !trans_b) run(am, bm);
  if (!trans_a && trans_b) run(am, bm.transpose());
  if (trans_a && !trans_b) run(am.transpose(), bm);
  if (trans_a && trans_b) run(am.transpose(), bm.transpose());
}

#if CADP_HAVE_OPENBLAS
void OpenBlasGemm(bool trans_a, bool trans_b, Index m, Index n, Index k, const float* a, Index lda,
                  const float* b, Index ldb, float beta, float* c, Index ldc) {
  // OpenBLAS' own pool is global: one thread, set once, before the first product.
  static std::once_flag once;
  std::call_once(once, [] { openblas_set_num_threads(1); });
  cblas_sgemm(CblasRowMajor, trans_a ? CblasTrans : CblasNoTrans,
              trans_b ? CblasTrans : CblasNoTrans, static_cast<blasint>(m), static_cast<blasint>(n),
              static_cast<blasint>(k), 1.0f, a, static_cast<blasint>(lda), b,
              static_cast<blasint>(ldb), beta, c, static_cast<blasint>(ldc));
}
#endif

#if CADP_HAVE_ONEDNN
void OneDnnGemm(bool trans_a, bool trans_b, Index m, Index n, Index k, const float* a, Index lda,
                const float* b, Index ldb, float beta, float* c, Index ldc) {
  // Debian's oneDNN runs on OpenMP, whose team size is a per-thread setting that threads not
  // created by OpenMP take from the environment (all cores): set it to one on each calling thread.
  thread_local bool single = [] {
    omp_set_num_threads(1);
    return true;
  }();
  (void)single;
  const dnnl_status_t s = dnnl_sgemm(trans_a ? 'T' : 'N', trans_b ? 'T' : 'N', m, n, k, 1.0f, a,
                                     lda, b, ldb, beta, c, ldc);
  CADP_CHECK(s == dnnl_success) << "dnnl_sgemm failed with status " << static_cast<int>(s);
}
#endif

std::atomic<std::vector<GemmShape>*> shape_log{nullptr};
std::atomic<int> backend_override{-1};  // a GemmBackend, or -1
std::mutex shape_log_mutex;

}  // namespace

void SetGemmShapeLog(std::vector<GemmShape>* log) { shape_log.store(log); }

void OverrideGemmBackend(std::optional<GemmBackend> backend) {
  backend_override.store(backend ? static_cast<int>(*backend) : -1);
}

std::string_view GemmBackendName(GemmBackend backend) {
  switch (backend) {
    case GemmBackend::kEigen:
      return "eigen";
    case GemmBackend::kOpenBlas:
      return "openblas";
    case GemmBackend::kOneDnn:
      return "onednn";
  }
  return "?";
}

std::vector<GemmBackend> AvailableGemmBackends() {
  std::vector<GemmBackend> out = {GemmBackend::kEigen};
#if CADP_HAVE_OPENBLAS
  out.push_back(GemmBackend::kOpenBlas);
#endif
#if CADP_HAVE_ONEDNN
  out.push_back(GemmBackend::kOneDnn);
#endif
  return out;
}

std::string_view GemmConfiguration() { return CADP_GEMM_CONFIG; }

GemmBackend ChosenGemmBackend(bool trans_a, bool trans_b, Index m, Index n, Index k) {
  (void)trans_a;
  (void)trans_b;
#if CADP_GEMM_ONEDNN
  (void)m, (void)n, (void)k;
  return GemmBackend::kOneDnn;
#elif CADP_GEMM_OPENBLAS
  (void)m, (void)n, (void)k;
  return GemmBackend::kOpenBlas;
#elif CADP_GEMM_AUTO && CADP_HAVE_ONEDNN
  // Measured by bench_gemm_backends on every product class of the learner and the acting policy
  // (docs/nn.md): oneDNN is the fastest in all of them but the transposed vector products (QMIX's
  // final-layer weight gradient, [1, TB] x [TB, E]), where Eigen's reduction wins.
  if (trans_a && (m == 1 || n == 1 || k == 1)) return GemmBackend::kEigen;
  return GemmBackend::kOneDnn;
#else
  (void)m, (void)n, (void)k;
  return GemmBackend::kEigen;
#endif
}

void GemmWith(GemmBackend backend, bool trans_a, bool trans_b, Index m, Index n, Index k,
              const float* a, Index lda, const float* b, Index ldb, float beta, float* c,
              Index ldc) {
  CADP_CHECK(beta == 0.0f || beta == 1.0f) << "Gemm: beta must be 0 or 1";
  if (m == 0 || n == 0) return;
  if (k == 0) {
    // The libraries differ on k = 0; the product is empty, so C is 0 or unchanged.
    if (beta == 0.0f) StridedOut<float>(c, m, n, Eigen::OuterStride<>(ldc)).setZero();
    return;
  }
  switch (backend) {
    case GemmBackend::kEigen:
      EigenGemm(trans_a, trans_b, m, n, k, a, lda, b, ldb, beta, c, ldc);
      return;
    case GemmBackend::kOpenBlas:
#if CADP_HAVE_OPENBLAS
      OpenBlasGemm(trans_a, trans_b, m, n, k, a, lda, b, ldb, beta, c, ldc);
      return;
#else
      break;
#endif
    case GemmBackend::kOneDnn:
#if CADP_HAVE_ONEDNN
      OneDnnGemm(trans_a, trans_b, m, n, k, a, lda, b, ldb, beta, c, ldc);
      return;
#else
      break;
#endif
  }
  CADP_CHECK(false) << "Gemm: backend " << GemmBackendName(backend) << " is not in this build";
}

template <>
void Gemm<float>(bool trans_a, bool trans_b, Index m, Index n, Index k, const float* a, Index lda,
                 const float* b, Index ldb, float beta, float* c, Index ldc) {
  if (std::vector<GemmShape>* log = shape_log.load(std::memory_order_relaxed)) {
    std::lock_guard<std::mutex> lock(shape_log_mutex);
    log->push_back({trans_a, trans_b, m, n, k});
  }
  const int forced = backend_override.load(std::memory_order_relaxed);
  GemmWith(
      forced >= 0 ? static_cast<GemmBackend>(forced) : ChosenGemmBackend(trans_a, trans_b, m, n, k),
      trans_a, trans_b, m, n, k, a, lda, b, ldb, beta, c, ldc);
}

template <>
void Gemm<double>(bool trans_a, bool trans_b, Index m, Index n, Index k, const double* a, Index lda,
                  const double* b, Index ldb, double beta, double* c, Index ldc) {
  CADP_CHECK(beta == 0.0 || beta == 1.0) << "Gemm: beta must be 0 or 1";
  if (m == 0 || n == 0) return;
  if (k == 0) {
    if (beta == 0.0) StridedOut<double>(c, m, n, Eigen::OuterStride<>(ldc)).setZero();
    return;
  }
  EigenGemm(trans_a, trans_b, m, n, k, a, lda, b, ldb, beta, c, ldc);
}

}  // namespace cadp::nn
