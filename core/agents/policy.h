// Policy: an immutable acting snapshot of an agent network (float32 weights), for the runtime and
// the PolicyService.
//
// A learner publishes one after each step (QLearner::Snapshot()); the runtime swaps the
// shared_ptr and calls Step for every environment step, then does epsilon-greedy over the
// available actions itself. Step runs one time step for E environments at once in plain Eigen
// (no tape), with the same equations as AgentNetwork (agent_network.h), both modes for CADP.
//
// Thread-safety: immutable after creation; Step is const and safe to call from any number of
// threads at once. Each thread keeps a scratch workspace (thread_local), so after a thread's
// first call for given sizes Step does not allocate.
//
// Example:
//   std::shared_ptr<const Policy> policy = learner->Snapshot();
//   std::vector<float> hidden(E * N * policy->hidden_size()), q(E * N * policy->n_actions());
//   RETURN_IF_ERROR(policy->Step(ExecutionMode::kDecentralized, obs, last_actions, hidden,
//                                absl::MakeSpan(hidden), absl::MakeSpan(q), {}));
#ifndef CADP_CORE_AGENTS_POLICY_H_
#define CADP_CORE_AGENTS_POLICY_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/agents/agent_config.h"
#include "core/agents/agent_network.h"
#include "core/nn/tensor.h"

namespace cadp {

// One named tensor in PyTorch's state_dict convention (weight [out, in], bias [out]).
struct NamedTensor {
  std::string name;
  std::vector<int64_t> shape;
  std::vector<float> data;  // row-major
};

// A parameter list's values as float32 NamedTensors (names and PyTorch shapes kept).
template <typename T>
std::vector<NamedTensor> ToNamedTensors(const nn::ParameterList<T>& params);

// What a policy's per-action outputs are: Q-values (the value-based agents: IQL, VDN, QMIX,
// QPLEX) or the logits of a stochastic policy (policy-gradient actors). Acting picks the default
// action selection from it (epsilon-greedy on values, sampling from logits), and the Act reply
// returns values as q_values, while action_probs holds the selection's distribution for both.
enum class ActionOutput { kValues, kLogits };

class Policy {
 public:
  // From an agent's full parameter list (every name of AgentNetwork::AppendParameters with its
  // shape; INVALID_ARGUMENT naming the first missing or mis-shaped tensor).
  static absl::StatusOr<std::shared_ptr<const Policy>> Create(
      const AgentConfig& config, const AgentInputLayout& layout, std::vector<NamedTensor> tensors,
      ActionOutput output = ActionOutput::kValues);
  // From a network's current weights (values copied, converted to float).
  template <typename T>
  static std::shared_ptr<const Policy> FromNetwork(AgentNetwork<T>& network,
                                                   ActionOutput output = ActionOutput::kValues);

  Policy(const Policy&) = delete;
  Policy& operator=(const Policy&) = delete;

  // One step for E environments, E = obs.size() / (N * O):
  //   obs [E*N*O], last_actions [E*N] (-1 = none, at episode start), hidden_in [E*N*H] (zeros at
  //   episode start) -> hidden_out [E*N*H] (may alias hidden_in), q_out [E*N*A],
  //   confidence_out [E*K*N*N] (centralized CADP only: [e, head, i, j]; pass an empty span to
  //   skip; decentralized CADP writes the identity; RNN agents need it empty).
  // avail_actions [E*N*A] is read only with AgentConfig::mask_dead_agents (an agent with only
  // action 0 available is dead and left out of the other agents' attention); may be empty
  // otherwise. INVALID_ARGUMENT on any size mismatch (nothing written).
  absl::Status Step(ExecutionMode mode, absl::Span<const float> obs,
                    absl::Span<const int32_t> last_actions, absl::Span<const float> hidden_in,
                    absl::Span<float> hidden_out, absl::Span<float> q_out,
                    absl::Span<float> confidence_out,
                    absl::Span<const uint8_t> avail_actions = {}) const;

  // What q_out holds: Q-values, or logits (the network's last layer is then the policy head).
  ActionOutput output() const { return output_; }
  int n_agents() const { return layout_.n_agents; }
  int n_actions() const { return layout_.n_actions; }
  int obs_size() const { return layout_.obs_size; }
  int input_size() const { return layout_.input_size; }
  int hidden_size() const { return config_.hidden_dim; }
  bool has_attention() const { return config_.kind == AgentKind::kCadp; }
  int attention_heads() const { return has_attention() ? config_.attention_heads : 0; }
  const AgentConfig& config() const { return config_; }
  const AgentInputLayout& input_layout() const { return layout_; }

  // The decentralized network's tensors by name, in state_dict order (docs/export.md): for CADP
  // every tensor except att.toqueries.weight and att.tokeys.weight (dead at deployment).
  std::vector<NamedTensor> ExportDecentralized() const;
  // Every tensor of the agent network.
  const std::vector<NamedTensor>& tensors() const { return tensors_; }

 private:
  struct Layer {
    nn::MatrixF weight;  // [out, in]
    nn::MatrixF bias;    // [1, out]; empty for none
  };

  Policy(const AgentConfig& config, const AgentInputLayout& layout,
         std::vector<NamedTensor> tensors, ActionOutput output);
  absl::Status Bind();
  // Parts of Step on the thread's workspace (policy.cc): the GRU step from ws.x-sized input to
  // ws.h, the advice of ws.x into ws.z (centralized) or ws.v, and the MAPPO actor's whole step.
  void GruStep(const nn::MatrixF& in, absl::Span<const float> hidden_in, int H) const;
  void ComputeAdvice(int E, bool centralized, bool mask_dead,
                     absl::Span<const uint8_t> avail_actions,
                     absl::Span<float> confidence_out) const;
  void StepMappo(int E, bool centralized, bool mask_dead, absl::Span<const uint8_t> avail_actions,
                 absl::Span<const float> hidden_in, absl::Span<float> hidden_out,
                 absl::Span<float> logits_out, absl::Span<float> confidence_out) const;
  static void LayerNormRows(const nn::MatrixF& in, const Layer& norm, nn::MatrixF* out);

  AgentConfig config_;
  AgentInputLayout layout_;
  std::vector<NamedTensor> tensors_;
  ActionOutput output_ = ActionOutput::kValues;
  Layer fc1_, fc2_, fc_inter_, fc_last0_, fc_last2_, toq_, tok_, tov_;
  // kMappo: the base's norms (weight [1, F]) and Linears, the GRU output norm, the action head.
  Layer feature_norm_, base_fc1_, base_norm1_, base_fc2_, base_norm2_, rnn_norm_, act_;
  nn::MatrixF w_ih_, w_hh_, b_ih_, b_hh_;
};

}  // namespace cadp

#endif  // CADP_CORE_AGENTS_POLICY_H_
