// AgentConfig: the agent network's hyperparameters (RunConfig.agent; defaults as PyMARL and the
// CADP authors' configs, design section 2).
#ifndef CADP_CORE_AGENTS_AGENT_CONFIG_H_
#define CADP_CORE_AGENTS_AGENT_CONFIG_H_

namespace cadp {

enum class AgentKind {
  kRnn,   // PyMARL's RNN agent: Linear-ReLU-GRUCell-Linear
  kCadp,  // the CADP agent: advice by multi-head self-attention over the agents of one env
};

enum class AdvicePath {
  kHead,       // the authors' code: m = ReLU(fc2 z) joins the GRU output in a fusion layer
  kRecurrent,  // the paper's equations: h = GRUCell([e; m], h)
};

// Whose network body the agent has. `kind` says whether it exchanges advice; the architecture says
// around what: kRnn/kCadp with kPymarl are PyMARL's RNNAgent and the CADP authors' ATTRNNAgent
// (CADP-VD); with kMappo they are marlbenchmark/on-policy's R_Actor and the authors' CADP-PG
// actor (cadp-reference 4.4, baselines-vd-pg 1.3), whose output is the logits of the policy.
enum class AgentArchitecture {
  kPymarl,  // Linear-ReLU-GRUCell-Linear (+ the CADP advice and head)
  kMappo,   // LayerNorm, two Linear-ReLU-LayerNorm blocks, GRU + LayerNorm, the action head
};

// Which forward of a CADP agent runs (RNN agents have only the decentralized one).
enum class ExecutionMode {
  kCentralized,    // CADP(C): advice exchange
  kDecentralized,  // CADP(D): confidence fixed to the identity, z_i = v_i
};

struct AgentConfig {
  AgentKind kind = AgentKind::kCadp;
  int hidden_dim = 64;
  int attention_heads = 4;
  int attention_embed_dim = 32;
  AdvicePath advice_path = AdvicePath::kHead;  // kPymarl only (CADP-PG has one path)
  AgentArchitecture architecture = AgentArchitecture::kPymarl;
  // kMappo: the GRU layer (rMAPPO) or none (on-policy's MLP `mappo`, used on corridor).
  bool recurrent = true;
  // kMappo: the orthogonal gain of the action head (on-policy's --gain: 0.01, 1 on MMM2).
  double head_gain = 0.01;
  bool input_last_action = true;
  bool input_agent_id = true;
  // Exclude dead agents (only no-op available) from the attention as keys (off, as the paper).
  bool mask_dead_agents = false;
};

}  // namespace cadp

#endif  // CADP_CORE_AGENTS_AGENT_CONFIG_H_
