// Gemm: the one place where core/nn multiplies matrices, with the library behind it chosen at
// build time (CMake option CADP_GEMM=auto|eigen|openblas|onednn) and, under `auto`, per product
// class by measurement (docs/nn.md, "GEMM backends").
//
// Every matrix is row-major, as the engine's tensors are: C[m, n] = beta C + op(A) op(B), with
// op(A) [m, k] and op(B) [k, n], op = transpose when the flag says so, and lda/ldb/ldc the row
// strides of the stored (untransposed) A, B and C. beta is 0 (overwrite: C may hold garbage,
// NaNs included) or 1 (accumulate).
//
// float goes to the chosen backend; double always runs on Eigen (oneDNN has no f64 GEMM, and the
// double path exists for the gradient checks and the PyTorch oracle, not for speed). Libraries
// run single-threaded (OpenBLAS' pool set to one thread, oneDNN's OpenMP team to one thread on
// each calling thread): our own thread pool owns the cores (core/nn/parallel.h).
//
// Thread-safety: safe for concurrent use from any number of threads on distinct C.
//
// Example:
//   // y[rows, out] = x[rows, in] * w[out, in]^T
//   cadp::nn::Gemm<float>(false, true, rows, out, in, x.data(), in, w.data(), in, 0.f,
//                         y.data(), out);
#ifndef CADP_CORE_NN_GEMM_H_
#define CADP_CORE_NN_GEMM_H_

#include <optional>
#include <string_view>
#include <vector>

#include "core/nn/tensor.h"

namespace cadp::nn {

enum class GemmBackend { kEigen, kOpenBlas, kOneDnn };

// "eigen", "openblas", "onednn".
std::string_view GemmBackendName(GemmBackend backend);

// The backends compiled into this build (kEigen always first).
std::vector<GemmBackend> AvailableGemmBackends();

// What CADP_GEMM selected, as a string ("auto", "eigen", "openblas", "onednn").
std::string_view GemmConfiguration();

// The backend Gemm<float> uses for this product (the per-class choice under `auto`).
GemmBackend ChosenGemmBackend(bool trans_a, bool trans_b, Index m, Index n, Index k);

// C = beta C + op(A) op(B) on the chosen backend (double: Eigen).
template <typename T>
void Gemm(bool trans_a, bool trans_b, Index m, Index n, Index k, const T* a, Index lda, const T* b,
          Index ldb, T beta, T* c, Index ldc);

// While set, every Gemm<float> call runs on `backend` instead of the chosen one (nullopt: back to
// the choice); for benchmarks that compare backends in one process (bench_training_throughput's
// baseline). The backend must be compiled in.
void OverrideGemmBackend(std::optional<GemmBackend> backend);

// The same on a named backend (for the backend comparison test and benchmarks); the backend
// must be one of AvailableGemmBackends() (aborts otherwise).
void GemmWith(GemmBackend backend, bool trans_a, bool trans_b, Index m, Index n, Index k,
              const float* a, Index lda, const float* b, Index ldb, float beta, float* c,
              Index ldc);

// The shape of one product, as Gemm received it.
struct GemmShape {
  bool trans_a = false, trans_b = false;
  Index m = 0, n = 0, k = 0;
  double flops() const { return 2.0 * static_cast<double>(m) * static_cast<double>(n) * k; }
  bool operator==(const GemmShape&) const = default;
};

// While set (not nullptr), every Gemm<float> call appends its shape to *log (under a lock; for
// benchmarks that time a pass's own products). Not for concurrent use with SetGemmShapeLog itself.
void SetGemmShapeLog(std::vector<GemmShape>* log);

}  // namespace cadp::nn

#endif  // CADP_CORE_NN_GEMM_H_
