// Every GEMM backend compiled into this build against Eigen, in float32, on every product shape
// the learner and the acting policy use (bench_gemm_backends lists them) in all four
// transpositions, overwriting and accumulating, with row strides wider than the rows.
#include "core/nn/gemm.h"

#include <cmath>
#include <limits>
#include <vector>

#include "core/util/rng.h"
#include "gtest/gtest.h"

namespace cadp::nn {
namespace {

struct Mnk {
  Index m, n, k;
};

// (M, N, K) of the products of one qmix_cadp learner step at 5m_vs_6m sizes (tall products come
// in 2048-row blocks, the last one 1120 rows), of one acting step of 8 environments, and the
// edge cases (dimensions of 1, odd sizes below the kernels' register blocks).
const std::vector<Mnk>& Shapes() {
  static const std::vector<Mnk> shapes = {
      {2048, 64, 72},   {1120, 128, 72}, {2048, 64, 128}, {2048, 192, 64},  {160, 192, 64},
      {2048, 12, 64},   {2240, 160, 98}, {2240, 32, 98},  {2240, 1, 32},    {2240, 32, 1},
      {1, 32, 2240},    {32, 98, 2240},  {12, 64, 11360}, {64, 128, 11360}, {160, 64, 192},
      {192, 64, 11200}, {40, 64, 72},    {40, 12, 64},    {40, 192, 64},    {1, 1, 1},
      {3, 5, 7},        {17, 1, 9},      {5, 13, 1},      {33, 31, 29},
  };
  return shapes;
}

// Fills a [rows, cols] operand stored with row stride ld (> cols where pad) and returns it.
std::vector<float> Operand(Index rows, Index cols, Index ld, Rng* rng) {
  std::vector<float> v(static_cast<size_t>(rows) * ld, std::numeric_limits<float>::quiet_NaN());
  for (Index r = 0; r < rows; ++r) {
    for (Index c = 0; c < cols; ++c) v[r * ld + c] = static_cast<float>(rng->Uniform(-1, 1));
  }
  return v;
}

TEST(GemmTest, EveryBackendMatchesEigenOnEveryShapeAndTransposition) {
  Rng rng(11);
  int compared = 0;
  for (const Mnk& s : Shapes()) {
    for (int trans = 0; trans < 4; ++trans) {
      for (const float beta : {0.0f, 1.0f}) {
        const bool ta = (trans & 1) != 0, tb = (trans & 2) != 0;
        const Index ar = ta ? s.k : s.m, ac = ta ? s.m : s.k;
        const Index br = tb ? s.n : s.k, bc = tb ? s.k : s.n;
        const Index lda = ac + 3, ldb = bc + 1, ldc = s.n + 2;  // strided rows
        const auto a = Operand(ar, ac, lda, &rng);
        const auto b = Operand(br, bc, ldb, &rng);
        auto c0 = Operand(s.m, s.n, ldc, &rng);
        if (beta == 0.0f) {
          // Overwrite must ignore what C held, NaNs included.
          for (Index r = 0; r < s.m; ++r) c0[r * ldc] = std::numeric_limits<float>::quiet_NaN();
        }
        auto want = c0;
        GemmWith(GemmBackend::kEigen, ta, tb, s.m, s.n, s.k, a.data(), lda, b.data(), ldb, beta,
                 want.data(), ldc);
        for (const GemmBackend backend : AvailableGemmBackends()) {
          auto got = c0;
          GemmWith(backend, ta, tb, s.m, s.n, s.k, a.data(), lda, b.data(), ldb, beta, got.data(),
                   ldc);
          // Each entry is a sum of k products of values in [-1, 1]: float32 rounding differs
          // between summation orders by at most ~k * 2^-24 relative to sum |a||b| <= k.
          const float tol = 1e-6f * static_cast<float>(s.k) + 1e-6f;
          for (Index r = 0; r < s.m; ++r) {
            for (Index c = 0; c < s.n; ++c) {
              ASSERT_NEAR(got[r * ldc + c], want[r * ldc + c], tol)
                  << GemmBackendName(backend) << " " << (ta ? "T" : "N") << (tb ? "T" : "N")
                  << " m=" << s.m << " n=" << s.n << " k=" << s.k << " beta=" << beta << " at ("
                  << r << ", " << c << ")";
            }
            // The padding past each row of C is never written.
            for (Index c = s.n; c < ldc; ++c) {
              ASSERT_TRUE(std::isnan(got[r * ldc + c]) || got[r * ldc + c] == c0[r * ldc + c]);
            }
          }
          ++compared;
        }
      }
    }
  }
  EXPECT_EQ(compared, static_cast<int>(AvailableGemmBackends().size() * Shapes().size() * 8));
}

TEST(GemmTest, ChosenBackendIsCompiledIn) {
  const auto available = AvailableGemmBackends();
  for (const Mnk& s : Shapes()) {
    for (int trans = 0; trans < 4; ++trans) {
      const GemmBackend chosen = ChosenGemmBackend(trans & 1, trans & 2, s.m, s.n, s.k);
      EXPECT_NE(std::find(available.begin(), available.end(), chosen), available.end())
          << GemmBackendName(chosen) << " under CADP_GEMM=" << GemmConfiguration();
    }
  }
}

TEST(GemmTest, DoubleRunsOnEigenAndMatchesALoop) {
  Rng rng(5);
  const Index m = 7, n = 5, k = 9;
  std::vector<double> a(m * k), b(n * k), c(m * n, 1.0);
  for (auto& v : a) v = rng.Uniform(-1, 1);
  for (auto& v : b) v = rng.Uniform(-1, 1);
  Gemm<double>(false, true, m, n, k, a.data(), k, b.data(), k, 1.0, c.data(), n);
  for (Index r = 0; r < m; ++r) {
    for (Index col = 0; col < n; ++col) {
      double want = 1.0;
      for (Index j = 0; j < k; ++j) want += a[r * k + j] * b[col * k + j];
      EXPECT_NEAR(c[r * n + col], want, 1e-12);
    }
  }
}

}  // namespace
}  // namespace cadp::nn
