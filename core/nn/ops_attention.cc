// The fused attention kernels: AttentionWeights (the confidence, softmax of q.k per head
// within a group) and AttentionApply (c times v), forward and backward, as plain loops over
// the tiny per-group blocks.
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/nn/ops.h"
#include "core/nn/ops_internal.h"
#include "core/util/logging.h"

namespace cadp::nn {
namespace {

using ops_internal::Mat;
using ops_internal::NodeOf;
using ops_internal::TapeOf;

// The blocks are tiny (N x N per head, N <= ~30, E ~ 32), so the kernels walk rows with plain
// loops: dot products over the E contiguous features of a head, and axpy updates that the
// compiler vectorizes. No per-block Eigen expression overhead.

// Each helper and kernel takes the head size as a template argument kDim when it is one of the
// common sizes (8, 16, 32, 64: fully unrolled, vectorized loops), or 0 and the runtime size n.

template <int kDim, typename T>
T Dot(const T* a, const T* b, Index n) {
  if constexpr (kDim > 0) {
    using Vec = Eigen::Matrix<T, 1, kDim>;
    return Eigen::Map<const Vec>(a).dot(Eigen::Map<const Vec>(b));
  } else {
    using Vec = Eigen::Matrix<T, 1, Eigen::Dynamic>;
    return Eigen::Map<const Vec>(a, n).dot(Eigen::Map<const Vec>(b, n));
  }
}

// y[0..n) += alpha * x[0..n).
template <int kDim, typename T>
void Axpy(T alpha, const T* __restrict x, T* __restrict y, Index n) {
  const Index m = kDim > 0 ? kDim : n;
  for (Index e = 0; e < m; ++e) y[e] += alpha * x[e];
}

// out[0..n) = sum_j w[j] * rows[j * stride .. + n) for j < count, then stored into dst (assign
// when `assign`, else add).
template <int kDim, typename T>
void WeightedRowSum(const T* w, const T* rows, Index stride, Index count, Index n_dim, bool assign,
                    T* __restrict tmp, T* __restrict dst) {
  if constexpr (kDim > 0) {
    // The sum lives in registers (a 32-float head is two AVX-512 vectors).
    using Vec = Eigen::Matrix<T, 1, kDim>;
    Vec acc = Vec::Zero();
    for (Index j = 0; j < count; ++j)
      acc.noalias() += w[j] * Eigen::Map<const Vec>(rows + j * stride);
    Eigen::Map<Vec> out(dst);
    if (assign) {
      out = acc;
    } else {
      out += acc;
    }
  } else {
    const Index n = n_dim;
    for (Index e = 0; e < n; ++e) tmp[e] = 0;
    for (Index j = 0; j < count; ++j) {
      if (w[j] != T(0)) Axpy<kDim>(w[j], rows + j * stride, tmp, n);
    }
    if (assign) {
      for (Index e = 0; e < n; ++e) dst[e] = tmp[e];
    } else {
      for (Index e = 0; e < n; ++e) dst[e] += tmp[e];
    }
  }
}

// AttentionWeights: in = {q, k}; i = {group, heads, head_dim}; s[0] = scale;
// aux[0] = dL of one block [group, group] and its transpose, aux[1] = a row scratch.
template <int kDim, typename T>
void AttentionWeightsBackwardImpl(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& q = tape.value(n.in[0]);
  const Mat<T>& k = tape.value(n.in[1]);
  const Index group = n.i[0], heads = n.i[1], dim = kDim > 0 ? kDim : n.i[2];
  const Index groups = q.rows() / group, width = q.cols();
  const T scale = n.s[0];
  const bool need_q = tape.requires_grad(n.in[0]);
  const bool need_k = tape.requires_grad(n.in[1]);
  bool q_ow = false, k_ow = false;
  T* gq = need_q ? tape.GradFor(n.in[0], &q_ow).data() : nullptr;
  T* gk = need_k ? tape.GradFor(n.in[1], &k_ow).data() : nullptr;
  n.aux[0].resize(2, group * group);
  n.aux[1].resize(1, dim);
  T* dl = n.aux[0].data();                   // dl[i * group + j]
  T* dlt = n.aux[0].data() + group * group;  // dlt[j * group + i]
  T* tmp = n.aux[1].data();
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      const Index base = g * group * width + h * dim;  // offset of (row g*group, head h)
      // Softmax backward, times the logit scale.
      for (Index i = 0; i < group; ++i) {
        const Index row = (g * heads + h) * group + i;
        const T* c = n.value.data() + row * group;
        const T* dc = n.grad.data() + row * group;
        T dot = 0;
        for (Index j = 0; j < group; ++j) dot += c[j] * dc[j];
        for (Index j = 0; j < group; ++j) {
          const T d = c[j] * (dc[j] - dot) * scale;
          dl[i * group + j] = d;
          dlt[j * group + i] = d;
        }
      }
      for (Index i = 0; i < group; ++i) {
        const Index off = base + i * width;
        // dq_i = sum_j dl_ij k_j; dk_i = sum_j dl_ji q_j.
        if (need_q)
          WeightedRowSum<kDim>(dl + i * group, k.data() + base, width, group, dim, q_ow, tmp,
                               gq + off);
        if (need_k)
          WeightedRowSum<kDim>(dlt + i * group, q.data() + base, width, group, dim, k_ow, tmp,
                               gk + off);
      }
    }
  }
  tape.AddGemmFlops(groups * heads * group, dim, group * ((need_q ? 1 : 0) + (need_k ? 1 : 0)));
}

// AttentionApply: in = {c, v}; i = {group, heads, head_dim}; aux[0] = c^T of one block,
// aux[1] = a row scratch.
template <int kDim, typename T>
void AttentionApplyBackwardImpl(Tape<T>& tape, Node<T>& n) {
  const Mat<T>& c = tape.value(n.in[0]);
  const Mat<T>& v = tape.value(n.in[1]);
  const Index group = n.i[0], heads = n.i[1], dim = kDim > 0 ? kDim : n.i[2];
  const Index groups = v.rows() / group, width = v.cols();
  const bool need_c = tape.requires_grad(n.in[0]);
  const bool need_v = tape.requires_grad(n.in[1]);
  bool c_ow = false, v_ow = false;
  T* gc = need_c ? tape.GradFor(n.in[0], &c_ow).data() : nullptr;
  T* gv = need_v ? tape.GradFor(n.in[1], &v_ow).data() : nullptr;
  n.aux[0].resize(1, group * group);
  n.aux[1].resize(1, dim);
  T* ct = n.aux[0].data();
  T* tmp = n.aux[1].data();
  const T* dz = n.grad.data();
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      const Index base = g * group * width + h * dim;
      const T* cb = c.data() + (g * heads + h) * group * group;
      if (need_c) {
        // dc_ij = dz_i . v_j
        for (Index i = 0; i < group; ++i) {
          T* gci = gc + ((g * heads + h) * group + i) * group;
          const T* dzi = dz + base + i * width;
          for (Index j = 0; j < group; ++j) {
            const T d = Dot<kDim>(dzi, v.data() + base + j * width, dim);
            gci[j] = c_ow ? d : gci[j] + d;
          }
        }
      }
      if (need_v) {
        // dv_j = sum_i c_ij dz_i
        for (Index i = 0; i < group; ++i) {
          for (Index j = 0; j < group; ++j) ct[j * group + i] = cb[i * group + j];
        }
        for (Index j = 0; j < group; ++j) {
          WeightedRowSum<kDim>(ct + j * group, dz + base, width, group, dim, v_ow, tmp,
                               gv + base + j * width);
        }
      }
    }
  }
  tape.AddGemmFlops(groups * heads * group, dim, group * ((need_c ? 1 : 0) + (need_v ? 1 : 0)));
}

// Calls fn<kDim>(args...) with the head size `dim` as a template argument when it is common.
#define CADP_NN_DISPATCH_HEAD_DIM(dim, fn, ...) \
  switch (dim) {                                \
    case 8:                                     \
      fn<8>(__VA_ARGS__);                       \
      break;                                    \
    case 16:                                    \
      fn<16>(__VA_ARGS__);                      \
      break;                                    \
    case 32:                                    \
      fn<32>(__VA_ARGS__);                      \
      break;                                    \
    case 64:                                    \
      fn<64>(__VA_ARGS__);                      \
      break;                                    \
    default:                                    \
      fn<0>(__VA_ARGS__);                       \
  }

template <typename T>
void AttentionWeightsBackward(Tape<T>& tape, Node<T>& n) {
  CADP_NN_DISPATCH_HEAD_DIM(n.i[2], AttentionWeightsBackwardImpl, tape, n);
}

template <typename T>
void AttentionApplyBackward(Tape<T>& tape, Node<T>& n) {
  CADP_NN_DISPATCH_HEAD_DIM(n.i[2], AttentionApplyBackwardImpl, tape, n);
}

// Forward loops: c [G*heads*group, group] from q, k; z [G*group, heads*dim] from c, v.
template <int kDim, typename T>
void AttentionWeightsForwardImpl(const Mat<T>& qv, const Mat<T>& kv, Index group, Index heads,
                                 Index dim_runtime, T scale, const Mat<T>* key_mask, Mat<T>* out) {
  const Index dim = kDim > 0 ? kDim : dim_runtime;
  const Index width = qv.cols(), groups = qv.rows() / group;
  constexpr T kNegInf = -std::numeric_limits<T>::infinity();
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      const Index base = g * group * width + h * dim;
      for (Index i = 0; i < group; ++i) {
        T* c = out->data() + ((g * heads + h) * group + i) * group;
        const T* qi = qv.data() + base + i * width;
        T max = kNegInf;
        for (Index j = 0; j < group; ++j) {
          const bool keep = key_mask == nullptr || i == j || (*key_mask)(g * group + j, 0) != T(0);
          c[j] = keep ? Dot<kDim>(qi, kv.data() + base + j * width, dim) * scale : kNegInf;
          max = std::max(max, c[j]);
        }
        T total = 0;
        for (Index j = 0; j < group; ++j) {
          c[j] = std::exp(c[j] - max);
          total += c[j];
        }
        const T inv = T(1) / total;
        for (Index j = 0; j < group; ++j) c[j] *= inv;
      }
    }
  }
}

template <int kDim, typename T>
void AttentionApplyForwardImpl(const Mat<T>& cv, const Mat<T>& vv, Index group, Index heads,
                               Index dim_runtime, Mat<T>* out) {
  const Index dim = kDim > 0 ? kDim : dim_runtime;
  const Index width = vv.cols(), groups = vv.rows() / group;
  out->setZero();
  for (Index g = 0; g < groups; ++g) {
    for (Index h = 0; h < heads; ++h) {
      const Index base = g * group * width + h * dim;
      for (Index i = 0; i < group; ++i) {
        const T* ci = cv.data() + ((g * heads + h) * group + i) * group;
        T* zi = out->data() + base + i * width;
        for (Index j = 0; j < group; ++j) {
          Axpy<kDim>(ci[j], vv.data() + base + j * width, zi, dim);
        }
      }
    }
  }
}

}  // namespace

template <typename T>
Var<T> AttentionWeights(Var<T> q, Var<T> k, Index group, Index heads, T scale,
                        const Matrix<T>* key_mask) {
  Tape<T>& tape = TapeOf(q);
  CADP_CHECK(q.rows() == k.rows() && q.cols() == k.cols()) << "AttentionWeights: q, k shapes";
  CADP_CHECK(group > 0 && q.rows() % group == 0 && heads > 0 && q.cols() % heads == 0)
      << "AttentionWeights: " << q.rows() << " rows in groups of " << group << ", " << q.cols()
      << " columns in " << heads << " heads";
  const Index groups = q.rows() / group, dim = q.cols() / heads;
  if (key_mask != nullptr) {
    CADP_CHECK(key_mask->rows() == q.rows() && key_mask->cols() == 1) << "key_mask shape";
  }
  Var<T> out = tape.NewNode(&AttentionWeightsBackward<T>, {q, k});
  Node<T>& n = NodeOf(out);
  n.i[0] = group;
  n.i[1] = heads;
  n.i[2] = dim;
  n.s[0] = scale;
  n.aux.resize(2);
  n.value.resize(groups * heads * group, group);
  CADP_NN_DISPATCH_HEAD_DIM(dim, AttentionWeightsForwardImpl, q.value(), k.value(), group, heads,
                            dim, scale, key_mask, &n.value);
  tape.AddGemmFlops(groups * heads * group, group, dim);
  return out;
}

template <typename T>
Var<T> AttentionApply(Var<T> c, Var<T> v, Index group, Index heads) {
  Tape<T>& tape = TapeOf(c);
  CADP_CHECK(group > 0 && v.rows() % group == 0 && heads > 0 && v.cols() % heads == 0 &&
             c.rows() == v.rows() * heads && c.cols() == group)
      << "AttentionApply: c [" << c.rows() << "," << c.cols() << "], v [" << v.rows() << ","
      << v.cols() << "], group " << group << ", heads " << heads;
  const Index groups = v.rows() / group, dim = v.cols() / heads;
  Var<T> out = tape.NewNode(&AttentionApplyBackward<T>, {c, v});
  Node<T>& n = NodeOf(out);
  n.aux.resize(2);
  n.i[0] = group;
  n.i[1] = heads;
  n.i[2] = dim;
  n.value.resize(v.rows(), v.cols());
  CADP_NN_DISPATCH_HEAD_DIM(dim, AttentionApplyForwardImpl, c.value(), v.value(), group, heads, dim,
                            &n.value);
  tape.AddGemmFlops(groups * heads * group, dim, group);
  return out;
}

#define CADP_NN_INSTANTIATE_ATTENTION(T)                                               \
  template Var<T> AttentionWeights(Var<T>, Var<T>, Index, Index, T, const Matrix<T>*); \
  template Var<T> AttentionApply(Var<T>, Var<T>, Index, Index);

CADP_NN_INSTANTIATE_ATTENTION(float)
CADP_NN_INSTANTIATE_ATTENTION(double)

}  // namespace cadp::nn
