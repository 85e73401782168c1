#include "core/agents/policy.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/envs/episode_batch.h"
#include "core/nn/gemm.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

using nn::Index;
using nn::MatrixF;

// Per-thread scratch; resizing to the same shape does not allocate.
struct Workspace {
  MatrixF x, e, gi, gh, h, q, k, v, z, m, cat, u, u2, out;
  std::vector<float> logits;
  std::vector<uint8_t> alive;
};

Workspace& ThreadWorkspace() {
  thread_local Workspace ws;
  return ws;
}

// out = in W^T + b, on the learner's GEMM backend (core/nn/gemm.h).
void Dense(const MatrixF& in, const MatrixF& w, const MatrixF& b, MatrixF* out) {
  out->resize(in.rows(), w.rows());
  nn::Gemm<float>(false, true, in.rows(), w.rows(), in.cols(), in.data(), in.cols(), w.data(),
                  w.cols(), 0.0f, out->data(), out->cols());
  if (b.size() > 0) out->rowwise() += b.row(0);
}

void ReluInPlace(MatrixF* m) { *m = m->cwiseMax(0.0f); }

}  // namespace

// PyTorch's LayerNorm over each row (biased variance, eps 1e-5, elementwise affine).
void Policy::LayerNormRows(const MatrixF& in, const Layer& norm, MatrixF* out) {
  constexpr float kEps = 1e-5f;
  out->resize(in.rows(), in.cols());
  const Index F = in.cols();
  for (Index r = 0; r < in.rows(); ++r) {
    const float* x = in.data() + r * F;
    float* y = out->data() + r * F;
    double mean = 0, var = 0;
    for (Index c = 0; c < F; ++c) mean += x[c];
    mean /= F;
    for (Index c = 0; c < F; ++c) var += (x[c] - mean) * (x[c] - mean);
    var /= F;
    const float inv = static_cast<float>(1.0 / std::sqrt(var + kEps));
    for (Index c = 0; c < F; ++c) {
      y[c] = (x[c] - static_cast<float>(mean)) * inv * norm.weight(0, c) + norm.bias(0, c);
    }
  }
}

namespace {

}  // namespace

Policy::Policy(const AgentConfig& config, const AgentInputLayout& layout,
               std::vector<NamedTensor> tensors, ActionOutput output)
    : config_(config), layout_(layout), tensors_(std::move(tensors)), output_(output) {}

absl::StatusOr<std::shared_ptr<const Policy>> Policy::Create(const AgentConfig& config,
                                                             const AgentInputLayout& layout,
                                                             std::vector<NamedTensor> tensors,
                                                             ActionOutput output) {
  RETURN_IF_ERROR(ValidateAgentConfig(config, layout.n_agents, layout.n_actions, layout.obs_size));
  // The expected names and shapes are those of a network of this configuration.
  Rng rng(0);
  AgentNetwork<float> reference(config, layout.n_agents, layout.n_actions, layout.obs_size, &rng);
  const auto expected = reference.NamedParameters();
  std::map<std::string, size_t> by_name;
  for (size_t k = 0; k < tensors.size(); ++k) by_name[tensors[k].name] = k;
  std::vector<NamedTensor> ordered;
  for (const auto& p : expected) {
    auto it = by_name.find(p.name);
    if (it == by_name.end()) {
      return absl::InvalidArgumentError(absl::StrCat("policy: missing tensor ", p.name));
    }
    NamedTensor& t = tensors[it->second];
    if (t.shape != p.param->shape || static_cast<Index>(t.data.size()) != p.param->value.size()) {
      return absl::InvalidArgumentError(absl::StrCat("policy: tensor ", p.name, " has shape [",
                                                     absl::StrJoin(t.shape, ","), "], expected [",
                                                     absl::StrJoin(p.param->shape, ","), "]"));
    }
    ordered.push_back(std::move(t));
  }
  std::shared_ptr<Policy> policy(new Policy(config, layout, std::move(ordered), output));
  RETURN_IF_ERROR(policy->Bind());
  return std::shared_ptr<const Policy>(std::move(policy));
}

template <typename T>
std::vector<NamedTensor> ToNamedTensors(const nn::ParameterList<T>& params) {
  std::vector<NamedTensor> tensors;
  tensors.reserve(params.size());
  for (const auto& p : params) {
    NamedTensor t;
    t.name = p.name;
    t.shape = p.param->shape;
    t.data.resize(p.param->value.size());
    for (Index k = 0; k < p.param->value.size(); ++k) {
      t.data[k] = static_cast<float>(p.param->value.data()[k]);
    }
    tensors.push_back(std::move(t));
  }
  return tensors;
}

template <typename T>
std::shared_ptr<const Policy> Policy::FromNetwork(AgentNetwork<T>& network, ActionOutput output) {
  auto policy = Create(network.config(), network.layout(),
                       ToNamedTensors(network.NamedParameters()), output);
  CADP_CHECK(policy.ok()) << policy.status();
  return *std::move(policy);
}

absl::Status Policy::Bind() {
  std::map<std::string, const NamedTensor*> by_name;
  for (const auto& t : tensors_) by_name[t.name] = &t;
  auto matrix = [&](const std::string& name, MatrixF* out) {
    auto it = by_name.find(name);
    if (it == by_name.end()) return false;
    const NamedTensor& t = *it->second;
    const Index rows = t.shape.size() == 2 ? t.shape[0] : 1;
    const Index cols = t.shape.size() == 2 ? t.shape[1] : t.shape[0];
    *out = nn::AsMatrix(t.data.data(), rows, cols);
    return true;
  };
  auto layer = [&](const std::string& prefix, Layer* l) {
    matrix(prefix + ".weight", &l->weight);
    matrix(prefix + ".bias", &l->bias);
  };
  layer("att.toqueries", &toq_);
  layer("att.tokeys", &tok_);
  layer("att.tovalues", &tov_);
  layer("fc1", &fc1_);
  layer("fc2", &fc2_);
  if (config_.architecture == AgentArchitecture::kMappo) {
    layer("base.feature_norm", &feature_norm_);
    layer("base.mlp.fc1.0", &base_fc1_);
    layer("base.mlp.fc1.2", &base_norm1_);
    layer("base.mlp.fc2.0.0", &base_fc2_);
    layer("base.mlp.fc2.0.2", &base_norm2_);
    layer("rnn.norm", &rnn_norm_);
    layer("act.action_out.linear", &act_);
    if (config_.recurrent &&
        (!matrix("rnn.rnn.weight_ih_l0", &w_ih_) || !matrix("rnn.rnn.weight_hh_l0", &w_hh_) ||
         !matrix("rnn.rnn.bias_ih_l0", &b_ih_) || !matrix("rnn.rnn.bias_hh_l0", &b_hh_))) {
      return absl::InvalidArgumentError("policy: missing GRU tensors");
    }
    return absl::OkStatus();
  }
  layer("fc_inter.0", &fc_inter_);
  layer("fc_last.0", &fc_last0_);
  layer("fc_last.2", &fc_last2_);
  if (!matrix("rnn.weight_ih", &w_ih_) || !matrix("rnn.weight_hh", &w_hh_) ||
      !matrix("rnn.bias_ih", &b_ih_) || !matrix("rnn.bias_hh", &b_hh_)) {
    return absl::InvalidArgumentError("policy: missing GRU tensors");
  }
  return absl::OkStatus();
}

absl::Status Policy::Step(ExecutionMode mode, absl::Span<const float> obs,
                          absl::Span<const int32_t> last_actions, absl::Span<const float> hidden_in,
                          absl::Span<float> hidden_out, absl::Span<float> q_out,
                          absl::Span<float> confidence_out,
                          absl::Span<const uint8_t> avail_actions) const {
  const int N = layout_.n_agents, O = layout_.obs_size, A = layout_.n_actions;
  const int H = config_.hidden_dim;
  if (obs.empty() || obs.size() % (static_cast<size_t>(N) * O) != 0) {
    return absl::InvalidArgumentError(absl::StrCat("Policy::Step: obs has ", obs.size(),
                                                   " values, not a multiple of N*O = ", N * O));
  }
  const int E = static_cast<int>(obs.size() / (static_cast<size_t>(N) * O));
  const size_t rows = static_cast<size_t>(E) * N;
  const int K = has_attention() ? config_.attention_heads : 0;
  const bool centralized = has_attention() && mode == ExecutionMode::kCentralized;
  auto size_error = [&](const char* what, size_t got, size_t want) {
    return absl::InvalidArgumentError(absl::StrCat("Policy::Step: ", what, " has ", got,
                                                   " values, expected ", want, " for ", E,
                                                   " environments"));
  };
  if (last_actions.size() != rows) return size_error("last_actions", last_actions.size(), rows);
  if (hidden_in.size() != rows * H) return size_error("hidden_in", hidden_in.size(), rows * H);
  if (hidden_out.size() != rows * H) return size_error("hidden_out", hidden_out.size(), rows * H);
  if (q_out.size() != rows * A) return size_error("q_out", q_out.size(), rows * A);
  if (!confidence_out.empty()) {
    if (!has_attention()) {
      return absl::InvalidArgumentError("Policy::Step: an RNN agent has no confidence matrices");
    }
    const size_t want = static_cast<size_t>(E) * K * N * N;
    if (confidence_out.size() != want) {
      return size_error("confidence_out", confidence_out.size(), want);
    }
  }
  const bool mask_dead = centralized && config_.mask_dead_agents;
  if (mask_dead && avail_actions.size() != rows * A) {
    return size_error("avail_actions (mask_dead_agents)", avail_actions.size(), rows * A);
  }
  for (size_t r = 0; r < rows; ++r) {
    if (last_actions[r] < -1 || last_actions[r] >= A) {
      return absl::InvalidArgumentError(absl::StrCat("Policy::Step: last action ", last_actions[r],
                                                     " of row ", r, " is outside [-1, ", A, ")"));
    }
  }

  Workspace& ws = ThreadWorkspace();
  BuildStepInputs(layout_, obs.data(), last_actions.data(), E, &ws.x);
  if (config_.architecture == AgentArchitecture::kMappo) {
    StepMappo(E, centralized, mask_dead, avail_actions, hidden_in, hidden_out, q_out,
              confidence_out);
    return absl::OkStatus();
  }
  Dense(ws.x, fc1_.weight, fc1_.bias, &ws.e);
  ReluInPlace(&ws.e);

  // Advice (CADP): z = sum_j c_ij v_j (centralized) or v_i (decentralized), m = ReLU(fc2 z).
  if (has_attention()) {
    ComputeAdvice(E, centralized, mask_dead, avail_actions, confidence_out);
    Dense(centralized ? ws.z : ws.v, fc2_.weight, fc2_.bias, &ws.m);
    ReluInPlace(&ws.m);
  }

  // GRU step (PyTorch GRUCell, gates r, z, n).
  const MatrixF* gru_in = &ws.e;
  if (has_attention() && config_.advice_path == AdvicePath::kRecurrent) {
    ws.cat.resize(rows, 2 * H);
    ws.cat.leftCols(H) = ws.e;
    ws.cat.rightCols(H) = ws.m;
    gru_in = &ws.cat;
  }
  GruStep(*gru_in, hidden_in, H);

  // Q head.
  if (!has_attention()) {
    Dense(ws.h, fc2_.weight, fc2_.bias, &ws.out);
  } else {
    const MatrixF* u = &ws.h;
    if (config_.advice_path == AdvicePath::kHead) {
      ws.cat.resize(rows, 2 * H);
      ws.cat.leftCols(H) = ws.h;
      ws.cat.rightCols(H) = ws.m;
      Dense(ws.cat, fc_inter_.weight, fc_inter_.bias, &ws.u);
      ReluInPlace(&ws.u);
      u = &ws.u;
    }
    Dense(*u, fc_last0_.weight, fc_last0_.bias, &ws.u2);
    ReluInPlace(&ws.u2);
    Dense(ws.u2, fc_last2_.weight, fc_last2_.bias, &ws.out);
  }
  std::copy(ws.out.data(), ws.out.data() + rows * A, q_out.data());
  std::copy(ws.h.data(), ws.h.data() + rows * H, hidden_out.data());
  return absl::OkStatus();
}

void Policy::GruStep(const MatrixF& in, absl::Span<const float> hidden_in, int H) const {
  // PyTorch's GRUCell, gates r, z, n.
  Workspace& ws = ThreadWorkspace();
  const Index rows = in.rows();
  Dense(in, w_ih_, b_ih_, &ws.gi);
  const auto h_prev = nn::AsMatrix(hidden_in.data(), rows, H);
  ws.gh.resize(rows, 3 * H);
  nn::Gemm<float>(false, true, rows, 3 * H, H, h_prev.data(), H, w_hh_.data(), w_hh_.cols(), 0.0f,
                  ws.gh.data(), 3 * H);
  ws.gh.rowwise() += b_hh_.row(0);
  ws.h.resize(rows, H);
  for (Index r = 0; r < rows; ++r) {
    for (int c = 0; c < H; ++c) {
      const float rg = 1.0f / (1.0f + std::exp(-(ws.gi(r, c) + ws.gh(r, c))));
      const float zg = 1.0f / (1.0f + std::exp(-(ws.gi(r, H + c) + ws.gh(r, H + c))));
      const float ng = std::tanh(ws.gi(r, 2 * H + c) + rg * ws.gh(r, 2 * H + c));
      ws.h(r, c) = ng + zg * (h_prev(r, c) - ng);
    }
  }
}

void Policy::ComputeAdvice(int E, bool centralized, bool mask_dead,
                           absl::Span<const uint8_t> avail_actions,
                           absl::Span<float> confidence_out) const {
  Workspace& ws = ThreadWorkspace();
  const int N = layout_.n_agents, A = layout_.n_actions, K = config_.attention_heads;
  const size_t rows = static_cast<size_t>(E) * N;
  const int D = config_.attention_embed_dim, W = K * D;
  Dense(ws.x, tov_.weight, tov_.bias, &ws.v);
  if (!centralized) {
    if (!confidence_out.empty()) {
      for (size_t k = 0; k < confidence_out.size(); ++k) {
        const size_t j = k % N, i = (k / N) % N;
        confidence_out[k] = i == j ? 1.0f : 0.0f;
      }
    }
    return;
  }
  Dense(ws.x, toq_.weight, toq_.bias, &ws.q);
  Dense(ws.x, tok_.weight, tok_.bias, &ws.k);
  ws.z.setZero(rows, W);
  ws.logits.resize(N);
  if (mask_dead) {
    ws.alive.resize(rows);
    for (size_t r = 0; r < rows; ++r) ws.alive[r] = !IsDeadAgent(&avail_actions[r * A], A);
  }
  const float scale = 1.0f / std::sqrt(static_cast<float>(D));
  for (int g = 0; g < E; ++g) {
    for (int h = 0; h < K; ++h) {
      for (int i = 0; i < N; ++i) {
        const float* qi = ws.q.data() + (static_cast<Index>(g) * N + i) * W + h * D;
        float max = -std::numeric_limits<float>::infinity();
        for (int j = 0; j < N; ++j) {
          const bool keep = !mask_dead || i == j || ws.alive[g * N + j];
          float s = -std::numeric_limits<float>::infinity();
          if (keep) {
            const float* kj = ws.k.data() + (static_cast<Index>(g) * N + j) * W + h * D;
            s = 0;
            for (int d = 0; d < D; ++d) s += qi[d] * kj[d];
            s *= scale;
          }
          ws.logits[j] = s;
          max = std::max(max, s);
        }
        float total = 0;
        for (int j = 0; j < N; ++j) {
          ws.logits[j] = std::exp(ws.logits[j] - max);
          total += ws.logits[j];
        }
        float* zi = ws.z.data() + (static_cast<Index>(g) * N + i) * W + h * D;
        for (int j = 0; j < N; ++j) {
          const float c = ws.logits[j] / total;
          if (!confidence_out.empty()) {
            confidence_out[((static_cast<size_t>(g) * K + h) * N + i) * N + j] = c;
          }
          const float* vj = ws.v.data() + (static_cast<Index>(g) * N + j) * W + h * D;
          for (int d = 0; d < D; ++d) zi[d] += c * vj[d];
        }
      }
    }
  }
}

void Policy::StepMappo(int E, bool centralized, bool mask_dead,
                       absl::Span<const uint8_t> avail_actions, absl::Span<const float> hidden_in,
                       absl::Span<float> hidden_out, absl::Span<float> logits_out,
                       absl::Span<float> confidence_out) const {
  Workspace& ws = ThreadWorkspace();
  const int A = layout_.n_actions, H = config_.hidden_dim;
  const size_t rows = static_cast<size_t>(E) * layout_.n_agents;
  // on-policy's MLPBase: feature norm, then (Linear, ReLU, LayerNorm) twice.
  LayerNormRows(ws.x, feature_norm_, &ws.e);
  Dense(ws.e, base_fc1_.weight, base_fc1_.bias, &ws.u);
  ReluInPlace(&ws.u);
  LayerNormRows(ws.u, base_norm1_, &ws.e);
  Dense(ws.e, base_fc2_.weight, base_fc2_.bias, &ws.u);
  ReluInPlace(&ws.u);
  LayerNormRows(ws.u, base_norm2_, &ws.e);
  const MatrixF* f = &ws.e;
  if (config_.recurrent) {
    GruStep(ws.e, hidden_in, H);
    LayerNormRows(ws.h, rnn_norm_, &ws.u2);
    f = &ws.u2;
    std::copy(ws.h.data(), ws.h.data() + rows * H, hidden_out.data());
  } else {
    std::fill(hidden_out.begin(), hidden_out.end(), 0.0f);
  }
  if (has_attention()) {
    ComputeAdvice(E, centralized, mask_dead, avail_actions, confidence_out);
    Dense(centralized ? ws.z : ws.v, fc1_.weight, fc1_.bias, &ws.m);
    ReluInPlace(&ws.m);
    ws.cat.resize(rows, 2 * H);
    ws.cat.leftCols(H) = *f;
    ws.cat.rightCols(H) = ws.m;
    Dense(ws.cat, fc2_.weight, fc2_.bias, &ws.u);
    f = &ws.u;
  }
  Dense(*f, act_.weight, act_.bias, &ws.out);
  std::copy(ws.out.data(), ws.out.data() + rows * A, logits_out.data());
}

std::vector<NamedTensor> Policy::ExportDecentralized() const {
  std::vector<NamedTensor> out;
  for (const auto& t : tensors_) {
    if (t.name == "att.toqueries.weight" || t.name == "att.tokeys.weight") continue;
    out.push_back(t);
  }
  return out;
}

template std::vector<NamedTensor> ToNamedTensors(const nn::ParameterList<float>&);
template std::vector<NamedTensor> ToNamedTensors(const nn::ParameterList<double>&);
template std::shared_ptr<const Policy> Policy::FromNetwork(AgentNetwork<float>&, ActionOutput);
template std::shared_ptr<const Policy> Policy::FromNetwork(AgentNetwork<double>&, ActionOutput);

}  // namespace cadp
