#include "core/nn/layers.h"

#include <Eigen/QR>
#include <cmath>

#include "core/util/logging.h"

namespace cadp::nn {

template <typename T>
void InitUniform(Parameter<T>* p, double bound, Rng* rng) {
  for (Index k = 0; k < p->value.size(); ++k) {
    p->value.data()[k] = static_cast<T>(rng->Uniform(-bound, bound));
  }
}

template <typename T>
void InitOrthogonal(Parameter<T>* p, double gain, Rng* rng) {
  const Index rows = p->value.rows(), cols = p->value.cols();
  const bool tall = rows >= cols;
  // A tall [max, min] Gaussian matrix; its thin Q has orthonormal columns.
  const Index big = tall ? rows : cols, small = tall ? cols : rows;
  Eigen::MatrixXd a(big, small);
  for (Index k = 0; k < a.size(); ++k) a.data()[k] = rng->Normal();
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(big, small);
  const Eigen::MatrixXd r = qr.matrixQR().topRows(small).template triangularView<Eigen::Upper>();
  for (Index c = 0; c < small; ++c) {
    if (r(c, c) < 0) q.col(c) *= -1.0;
  }
  q *= gain;
  if (tall) {
    p->value = q.cast<T>();
  } else {
    p->value = q.transpose().cast<T>();
  }
}

template <typename T>
void InitConstant(Parameter<T>* p, T value) {
  p->value.setConstant(value);
}

// ---- Linear ----

template <typename T>
Linear<T>::Linear(Index in_features, Index out_features, bool bias, Rng* rng)
    : has_bias_(bias),
      weight_(out_features, in_features, {out_features, in_features}),
      bias_(bias ? 1 : 0, bias ? out_features : 0,
            bias ? std::vector<int64_t>{out_features} : std::vector<int64_t>{0}) {
  const double bound = 1.0 / std::sqrt(static_cast<double>(in_features));
  InitUniform(&weight_, bound, rng);
  if (bias) InitUniform(&bias_, bound, rng);
}

template <typename T>
Var<T> Linear<T>::Forward(Tape<T>& tape, Var<T> x, Activation act) {
  return nn::LinearOp(x, tape.Param(&weight_), has_bias_ ? tape.Param(&bias_) : Var<T>(), act);
}

template <typename T>
void Linear<T>::AppendParameters(absl::string_view prefix, ParameterList<T>* out) {
  out->push_back({JoinName(prefix, "weight"), &weight_});
  if (has_bias_) out->push_back({JoinName(prefix, "bias"), &bias_});
}

// ---- GRUCell ----

template <typename T>
GRUCell<T>::GRUCell(Index input_size, Index hidden_size, Rng* rng)
    : weight_ih_(3 * hidden_size, input_size, {3 * hidden_size, input_size}),
      weight_hh_(3 * hidden_size, hidden_size, {3 * hidden_size, hidden_size}),
      bias_ih_(1, 3 * hidden_size, {3 * hidden_size}),
      bias_hh_(1, 3 * hidden_size, {3 * hidden_size}) {
  const double bound = 1.0 / std::sqrt(static_cast<double>(hidden_size));
  InitUniform(&weight_ih_, bound, rng);
  InitUniform(&weight_hh_, bound, rng);
  InitUniform(&bias_ih_, bound, rng);
  InitUniform(&bias_hh_, bound, rng);
}

template <typename T>
Var<T> GRUCell<T>::Forward(Tape<T>& tape, Var<T> x, Var<T> h) {
  return Unroll(tape, x, h, 1);
}

template <typename T>
Var<T> GRUCell<T>::Unroll(Tape<T>& tape, Var<T> x, Var<T> h0, Index steps) {
  CADP_CHECK(h0.cols() == hidden_size() && x.rows() == steps * h0.rows())
      << "GRUCell::Unroll: x [" << x.rows() << "," << x.cols() << "], h0 [" << h0.rows() << ","
      << h0.cols() << "], " << steps << " steps";
  Var<T> gi = nn::LinearOp(x, tape.Param(&weight_ih_), tape.Param(&bias_ih_));
  return GruRecurrence(gi, tape.Param(&weight_hh_), tape.Param(&bias_hh_), h0, steps);
}

template <typename T>
void GRUCell<T>::AppendParameters(absl::string_view prefix, ParameterList<T>* out) {
  out->push_back({JoinName(prefix, "weight_ih"), &weight_ih_});
  out->push_back({JoinName(prefix, "weight_hh"), &weight_hh_});
  out->push_back({JoinName(prefix, "bias_ih"), &bias_ih_});
  out->push_back({JoinName(prefix, "bias_hh"), &bias_hh_});
}

// ---- MultiHeadSelfAttention ----

template <typename T>
MultiHeadSelfAttention<T>::MultiHeadSelfAttention(Index input_size, Index heads, Index head_dim,
                                                  Rng* rng)
    : heads_(heads),
      head_dim_(head_dim),
      toqueries_(input_size, heads * head_dim, /*bias=*/false, rng),
      tokeys_(input_size, heads * head_dim, /*bias=*/false, rng),
      tovalues_(input_size, heads * head_dim, /*bias=*/false, rng) {}

template <typename T>
typename MultiHeadSelfAttention<T>::Output MultiHeadSelfAttention<T>::Forward(
    Tape<T>& tape, Var<T> x, Index group, const Matrix<T>* agent_mask) {
  Output out;
  Var<T> q = toqueries_.Forward(tape, x);
  Var<T> k = tokeys_.Forward(tape, x);
  out.values = tovalues_.Forward(tape, x);
  const T scale = T(1) / std::sqrt(static_cast<T>(head_dim_));
  out.confidence = AttentionWeights(q, k, group, heads_, scale, agent_mask);
  out.z = AttentionApply(out.confidence, out.values, group, heads_);
  return out;
}

template <typename T>
void MultiHeadSelfAttention<T>::AppendParameters(absl::string_view prefix, ParameterList<T>* out) {
  toqueries_.AppendParameters(JoinName(prefix, "toqueries"), out);
  tokeys_.AppendParameters(JoinName(prefix, "tokeys"), out);
  tovalues_.AppendParameters(JoinName(prefix, "tovalues"), out);
}

// ---- LayerNorm ----

template <typename T>
LayerNorm<T>::LayerNorm(Index features, T eps)
    : eps_(eps), weight_(1, features, {features}), bias_(1, features, {features}) {
  weight_.value.setOnes();
}

template <typename T>
Var<T> LayerNorm<T>::Forward(Tape<T>& tape, Var<T> x) {
  return LayerNormRows(x, tape.Param(&weight_), tape.Param(&bias_), eps_);
}

template <typename T>
void LayerNorm<T>::AppendParameters(absl::string_view prefix, ParameterList<T>* out) {
  out->push_back({JoinName(prefix, "weight"), &weight_});
  out->push_back({JoinName(prefix, "bias"), &bias_});
}

template void InitUniform(Parameter<float>*, double, Rng*);
template void InitUniform(Parameter<double>*, double, Rng*);
template void InitOrthogonal(Parameter<float>*, double, Rng*);
template void InitOrthogonal(Parameter<double>*, double, Rng*);
template void InitConstant(Parameter<float>*, float);
template void InitConstant(Parameter<double>*, double);
template class Linear<float>;
template class Linear<double>;
template class GRUCell<float>;
template class GRUCell<double>;
template class MultiHeadSelfAttention<float>;
template class MultiHeadSelfAttention<double>;
template class LayerNorm<float>;
template class LayerNorm<double>;

}  // namespace cadp::nn
