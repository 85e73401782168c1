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
  AdvicePath advice_path = AdvicePath::kHead;
  bool input_last_action = true;
  bool input_agent_id = true;
  // Exclude dead agents (only no-op available) from the attention as keys (off, as the paper).
  bool mask_dead_agents = false;
};

}  // namespace cadp

#endif  // CADP_CORE_AGENTS_AGENT_CONFIG_H_
