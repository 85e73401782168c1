// AgentNetwork: the trainable agent network shared by all agents of a team, on the nn::Tape.
//
// Two kinds (AgentConfig::kind):
//  - kRnn, PyMARL's RNNAgent: e = ReLU(fc1 x); h = GRUCell(e, h); Q = fc2 h.
//  - kCadp, the CADP agent (design section 2, cadp-reference section 1). q, k and v are bias-free
//    projections of the agent input x; the confidence c^k_ij = softmax_j(q_i . k_j / sqrt(E)) runs
//    over the N agents of one environment at one time step (including i); z_i = sum_j c_ij v_j
//    (heads concatenated head-major). In the decentralized forward c = I, so z_i = v_i.
//      advice path kHead (default, the authors' code):
//        e = ReLU(fc1 x); h = GRUCell(e, h); m = ReLU(fc2 z); u = ReLU(fc_inter.0 [h; m]);
//        Q = fc_last.2 ReLU(fc_last.0 u)
//      advice path kRecurrent (the paper's equations, Algorithms 1-2):
//        e = ReLU(fc1 x); m = ReLU(fc2 z); h = GRUCell([e; m], h); Q = fc_last.2 ReLU(fc_last.0 h)
//
// With AgentConfig::architecture kMappo (marlbenchmark/on-policy's R_Actor, baselines-vd-pg 1.3):
//   f = LN(ReLU(fc2.0 LN(ReLU(fc1.0 LN_feature(x)))))          (the MLPBase, layer_N = 1)
//   h = GRU(f, h); f = LN_rnn(h)                               (recurrent only; h is carried raw)
//   kRnn:  logits = act(f)
//   kCadp: a = ReLU(fc1 z), z the advice of the raw input x (as above; v_i when decentralized);
//          logits = act(fc2 [f; a])                           (the authors' CADP-PG actor, 4.4)
// Orthogonal init as on-policy: gain sqrt(2) on the base, 1 on the GRU, head_gain on act, zero
// biases; the CADP layers (att, fc1, fc2) keep PyTorch's default. The output `q` holds logits.
//
// Input x_i = [o_i | one-hot of agent i's previous action (zeros at t = 0) | one-hot of i], the
// last two present when AgentConfig::input_last_action / input_agent_id are set (PyMARL's
// BasicMAC._build_inputs order).
//
// Rows follow core/nn/tensor.h: a pass over `steps` time steps of E environments uses time-major
// rows (t*E + e)*N + i. Only the GRU recurrence walks the steps; fc1, q/k/v, the attention and
// (after the recurrence) the fusion and the Q head run once over all rows (design section 7).
//
// Parameter names are the PyTorch state_dict names of the authors' ATTRNNAgent (fc1.weight,
// rnn.weight_ih, att.toqueries.weight, fc_inter.0.weight, fc_last.2.bias, ...), of PyMARL's
// RNNAgent (fc1, rnn, fc2) and of on-policy's R_Actor (base.feature_norm, base.mlp.fc1.0,
// rnn.rnn.weight_ih_l0, rnn.norm, act.action_out.linear, and the CADP-PG att, fc1, fc2);
// docs/export.md lists them all.
//
// Not thread-safe (a learner owns it); acting uses an immutable Policy snapshot (policy.h).
//
// Example (a learner's unroll over a batch of B episodes with T+1 slots):
//   AgentNetwork<float> agent(config, n_agents, n_actions, obs_size, &rng);
//   nn::MatrixF x;
//   BuildAgentInputs(agent.layout(), batch, &x);
//   auto out = agent.Forward(tape, tape.InputRef(&x), tape.Input(h0), batch.max_t + 1,
//                            batch.batch_size, ExecutionMode::kCentralized);
//   // out.q [(T+1)*B*N, A], out.confidence [(T+1)*B*K*N, N]
#ifndef CADP_CORE_AGENTS_AGENT_NETWORK_H_
#define CADP_CORE_AGENTS_AGENT_NETWORK_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/agents/agent_config.h"
#include "core/envs/episode_batch.h"
#include "core/nn/layers.h"
#include "core/nn/tape.h"
#include "core/util/rng.h"

namespace cadp {

// Where each part of the agent input sits (the same for every agent).
struct AgentInputLayout {
  int n_agents = 0;
  int n_actions = 0;
  int obs_size = 0;
  int last_action_offset = -1;  // -1 when absent; else n_actions columns from here
  int agent_id_offset = -1;     // -1 when absent; else n_agents columns from here
  int input_size = 0;
};

AgentInputLayout MakeAgentInputLayout(const AgentConfig& config, int n_agents, int n_actions,
                                      int obs_size);

// Checks an agent configuration against environment sizes (INVALID_ARGUMENT naming the field).
absl::Status ValidateAgentConfig(const AgentConfig& config, int n_agents, int n_actions,
                                 int obs_size);

// Writes the time-major agent inputs of a whole batch: x [(T+1)*B*N, input_size], row
// (t*B + b)*N + i. The previous action at slot t > 0 is actions[b, t-1, i]; none at slot 0.
template <typename T>
void BuildAgentInputs(const AgentInputLayout& layout, const EpisodeBatch& batch, nn::Matrix<T>* x);

// Writes one step's inputs for E environments: obs [E*N*O], last_actions [E*N] (-1 = none) ->
// x [E*N, input_size].
template <typename T>
void BuildStepInputs(const AgentInputLayout& layout, const float* obs, const int32_t* last_actions,
                     int envs, nn::Matrix<T>* x);

// on-policy's MLPBase with layer_N = 1: feature LayerNorm, then two blocks of Linear, ReLU,
// LayerNorm (hidden Linear layers orthogonal with gain sqrt(2), zero bias). Shared by the MAPPO
// actor and critic. Names: feature_norm, mlp.fc1.0, mlp.fc1.2, mlp.fc2.0.0, mlp.fc2.0.2.
template <typename T>
class MlpBase : public nn::Module<T> {
 public:
  MlpBase(nn::Index in, nn::Index hidden, Rng* rng);
  nn::Var<T> Forward(nn::Tape<T>& tape, nn::Var<T> x);
  void AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) override;

 private:
  nn::LayerNorm<T> feature_norm_;
  nn::Linear<T> fc1_;
  nn::LayerNorm<T> norm1_;
  nn::Linear<T> fc2_;
  nn::LayerNorm<T> norm2_;
};

// on-policy's RNNLayer parameters (one layer): a GRU (orthogonal weights, gain 1, zero biases)
// named like torch.nn.GRU (rnn.weight_ih_l0, ...), appended under `prefix`.
template <typename T>
void AppendTorchGruParameters(absl::string_view prefix, nn::GRUCell<T>* gru,
                              nn::ParameterList<T>* out);
template <typename T>
void InitOrthogonalGru(nn::GRUCell<T>* gru, Rng* rng);

template <typename T>
class AgentNetwork : public nn::Module<T> {
 public:
  struct Output {
    nn::Var<T> q;           // [steps*E*N, A]
    nn::Var<T> hidden;      // [steps*E*N, H], the hidden state after each step (invalid for a
                            // non-recurrent MAPPO actor)
    nn::Var<T> confidence;  // [steps*E*K*N, N] (centralized CADP only; invalid otherwise)
  };

  // The config must be valid (ValidateAgentConfig); weights use PyTorch's default init from rng.
  AgentNetwork(const AgentConfig& config, int n_agents, int n_actions, int obs_size, Rng* rng);
  AgentNetwork(const AgentNetwork&) = delete;
  AgentNetwork& operator=(const AgentNetwork&) = delete;

  // x [steps*E*N, input_size] time-major, h0 [E*N, H]. key_mask (CADP with mask_dead_agents),
  // if not null, is [steps*E*N, 1] with 0 for dead agents, which are left out of the other
  // agents' attention. RNN agents ignore the mode.
  Output Forward(nn::Tape<T>& tape, nn::Var<T> x, nn::Var<T> h0, nn::Index steps, nn::Index envs,
                 ExecutionMode mode, const nn::Matrix<T>* key_mask = nullptr);

  const AgentConfig& config() const { return config_; }
  const AgentInputLayout& layout() const { return layout_; }
  int hidden_size() const { return config_.hidden_dim; }
  bool has_attention() const { return config_.kind == AgentKind::kCadp; }
  bool is_mappo() const { return config_.architecture == AgentArchitecture::kMappo; }

  // The authors' state_dict order: fc1, rnn, att, fc2, fc_inter, fc_last (kHead); fc1, rnn, att,
  // fc2, fc_last (kRecurrent); fc1, rnn, fc2 (kRnn); base, rnn, att, fc1, fc2, act (kMappo).
  void AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) override;

 private:
  Output ForwardMappo(nn::Tape<T>& tape, nn::Var<T> x, nn::Var<T> h0, nn::Index steps,
                      ExecutionMode mode, const nn::Matrix<T>* key_mask);

  AgentConfig config_;
  AgentInputLayout layout_;
  // kMappo: on-policy's MLPBase, the GRU's output norm and the action head.
  std::unique_ptr<MlpBase<T>> base_;
  std::unique_ptr<nn::LayerNorm<T>> rnn_norm_;
  std::unique_ptr<nn::Linear<T>> act_;
  std::unique_ptr<nn::Linear<T>> fc1_;
  std::unique_ptr<nn::GRUCell<T>> rnn_;
  std::unique_ptr<nn::MultiHeadSelfAttention<T>> att_;
  std::unique_ptr<nn::Linear<T>> fc2_;
  std::unique_ptr<nn::Linear<T>> fc_inter_;
  std::unique_ptr<nn::Linear<T>> fc_last0_;
  std::unique_ptr<nn::Linear<T>> fc_last2_;
};

extern template class MlpBase<float>;
extern template class MlpBase<double>;
extern template class AgentNetwork<float>;
extern template class AgentNetwork<double>;

}  // namespace cadp

#endif  // CADP_CORE_AGENTS_AGENT_NETWORK_H_
