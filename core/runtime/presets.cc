#include "core/runtime/presets.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace cadp {
namespace {

// The published configs of the other value-decomposition baselines (baselines-vd-pg.md sections 2
// and 3): PyMARL's RMSprop (lr 5e-4, alpha 0.99, eps 1e-5), where the CADP presets use the
// authors' Adam; batch, buffer, target interval, epsilon schedule and double Q as the defaults.
void PymarlOptimizer(RunConfig& c) { c.learner.optimizer = OptimizerKind::kRmsProp; }

// oxwhirl/wqmix's ow_qmix.yaml / cw_qmix.yaml: QMIX with two-layer hypernetworks (embed 32,
// hypernet_embed 64), the central RNN agent (64) and feed-forward mixer (256), both loss
// coefficients 1; alpha the paper's SMAC values (OW 0.5, CW 0.75; the repository's yaml has 0.1).
void WeightedQmix(RunConfig& c, WqmixWeighting weighting, double alpha) {
  PymarlOptimizer(c);
  c.learner.name = "max_q_learner";
  c.mixer.Set("qmix", "hypernet_layers", 2).Set("qmix", "hypernet_embed", 64);
  c.learner.wqmix.weighting = weighting;
  c.learner.wqmix.alpha = alpha;
}

void OwQmix(RunConfig& c) { WeightedQmix(c, WqmixWeighting::kOptimistic, 0.5); }
void CwQmix(RunConfig& c) { WeightedQmix(c, WqmixWeighting::kCentral, 0.75); }

// PyMARL's qtran.yaml: qtran_base, qtran_paper, network_size small, mixing_embed_dim 64,
// opt_loss 1, nopt_min_loss 0.1 (the learner.qtran defaults); no mixer of the registry.
void Qtran(RunConfig& c) {
  PymarlOptimizer(c);
  c.learner.name = "qtran_learner";
}

// marlbenchmark/on-policy's MAPPO (baselines-vd-pg 1.9): the R_Actor and R_Critic, 8 rollout
// environments of 400 steps, Adam 5e-4 (eps 1e-5) for both networks, ppo_epoch 15 and clip 0.2
// by default (per map below), GAE 0.95, chunks of 10; the CADP-PG actor's pruning coefficient is
// the authors' hard-coded 0.5 (cadp-reference 2.2).
void Mappo(RunConfig& c) {
  c.learner.name = "mappo";
  c.agent.architecture = AgentArchitecture::kMappo;
  c.agent.input_last_action = true;  // on-policy's SMAC obs holds the last actions and the id
  c.agent.input_agent_id = true;
  c.runner.parallel_envs = 8;
  c.learner.ppo = PpoConfig();
  c.pruning.alpha = 0.5;
}

struct PresetDef {
  const char* name;
  const char* description;
  AgentKind agent;
  const char* mixer;  // a registered mixer (core/mixers/registry.h)
  double alpha;  // the authors' config value (QMIX_CADP 0.5; VDN_CADP and QPLEX_CADP 1.0)
  // The algorithm's own values (learner.name and its section) when it is not the q_learner.
  void (*algorithm)(RunConfig&) = nullptr;
};

constexpr PresetDef kPresets[] = {
    {"qmix_cadp", "CADP on QMIX (the paper's main method; authors' QMIX_CADP config)",
     AgentKind::kCadp, "qmix", 0.5},
    {"vdn_cadp", "CADP on VDN (authors' VDN_CADP config)", AgentKind::kCadp, "vdn", 1.0},
    {"qplex_cadp", "CADP on QPLEX (authors' QPLEX_CADP config, with the pruning loss applied)",
     AgentKind::kCadp, "qplex", 1.0},
    {"qmix", "QMIX with PyMARL's RNN agent", AgentKind::kRnn, "qmix", 0.0},
    {"vdn", "VDN with PyMARL's RNN agent", AgentKind::kRnn, "vdn", 0.0},
    {"qplex", "QPLEX (DMAQ-Qatten) with PyMARL's RNN agent", AgentKind::kRnn, "qplex", 0.0},
    {"iql", "Independent Q-learning with PyMARL's RNN agent", AgentKind::kRnn, "none", 0.0},
    {"ow_qmix", "OW-QMIX: Weighted QMIX, optimistic weighting, alpha 0.5 (oxwhirl/wqmix)",
     AgentKind::kRnn, "qmix", 0.0, OwQmix},
    {"cw_qmix", "CW-QMIX: Weighted QMIX, centrally-weighted, alpha 0.75 (oxwhirl/wqmix)",
     AgentKind::kRnn, "qmix", 0.0, CwQmix},
    {"qtran", "QTRAN-base with PyMARL's RNN agent (PyMARL's qtran_learner)", AgentKind::kRnn,
     "none", 0.0, Qtran},
    {"mappo", "MAPPO (marlbenchmark/on-policy's rMAPPO; the MLP actor on corridor)",
     AgentKind::kRnn, "none", 0.0, Mappo},
    {"mappo_cadp", "CADP on MAPPO (the authors' CADP-PG actor on rMAPPO)", AgentKind::kCadp,
     "none", 0.5, Mappo},
};

// on-policy's SMAC scripts per map (baselines-vd-pg 1.10, cadp-reference 5.6): 10M steps, the
// CADP scripts' cadp_breakpoint 6M; our budget for combat/3m (not in the paper: docs/results.md).
void ApplyMappoScenarioValues(absl::string_view scenario, RunConfig& c) {
  c.t_max = 10000000;
  c.pruning.start_t_env = 6000000;
  if (scenario == "combat/5m_vs_6m") {
    c.learner.ppo.epochs = 10;
    c.learner.ppo.clip = 0.05;
  } else if (scenario == "combat/corridor") {
    c.learner.ppo.epochs = 5;
    c.agent.recurrent = false;  // the `mappo` (MLP) script
  } else if (scenario == "combat/3s5z_vs_3s6z") {
    c.learner.ppo.epochs = 5;
  } else if (scenario == "combat/3m") {
    c.t_max = 1000000;
    c.pruning.start_t_env = 400000;
  } else if (scenario.substr(0, 7) == "matrix/") {
    c.t_max = 100000;
    c.pruning.start_t_env = 50000;
    c.learner.ppo.rollout_length = 100;
  }
}

// The paper's appendix B and figure budgets, per scenario.
void ApplyScenarioValues(const PresetDef& p, absl::string_view scenario, RunConfig& c) {
  const bool cadp = p.agent == AgentKind::kCadp;
  if (scenario == "combat/5m_vs_6m") {
    // Paper: alpha 1.0; 1M-step curves; T about three quarters (authors: t_max 1.05M, T 700k).
    if (cadp) c.pruning.alpha = 1.0;
  } else if (scenario == "combat/corridor" || scenario == "combat/3s5z_vs_3s6z") {
    // Paper: alpha 0.5, epsilon annealed over 500k for every method, 4M-step curves, T ~3/4.
    if (cadp) c.pruning.alpha = 0.5;
    c.exploration.epsilon_anneal_t_env = 500000;
    c.t_max = 4050000;
    c.pruning.start_t_env = 3000000;
  } else if (scenario == "combat/3m") {
    // Our budget for the easy 3m (not in the paper; docs/results.md): CADP(C) wins over 0.9 of
    // the test episodes by 150k steps, and at alpha 0.5 the confidence rose only ~0.045 per 10k
    // steps of pruning (measured), so pruning starts at 150k with the paper's marine-map alpha
    // (1.0, as on 5m_vs_6m) and has 250k steps to bring C to the identity.
    c.t_max = 400000;
    c.pruning.start_t_env = 150000;
    if (cadp) c.pruning.alpha = 1.0;
  } else if (scenario == "football/academy_3_vs_1_with_keeper" ||
             scenario == "football/academy_counterattack_easy") {
    // Paper appendix B for GRF: RMSprop (lr 5e-4, alpha 0.99, no momentum) for every method;
    // pruning alpha 50 (3_vs_1_with_keeper) and 30 (counterattack_easy); T about three fifths,
    // 3M and 6M in the text, with the figures' 5M and 10M axes. The authors' repository differs:
    // its alg yamls keep Adam (RMSprop is a README command-line flag) and t_max 1.05M, which
    // overrides gfootball.yaml's 10.05M unless given on the command line.
    const bool three_vs_one = scenario == "football/academy_3_vs_1_with_keeper";
    c.learner.optimizer = OptimizerKind::kRmsProp;
    if (cadp) c.pruning.alpha = three_vs_one ? 50.0 : 30.0;
    c.t_max = three_vs_one ? 5050000 : 10050000;
    c.pruning.start_t_env = three_vs_one ? 3000000 : 6000000;
  } else if (scenario.substr(0, 7) == "matrix/") {
    // One-step games: short runs, frequent target updates.
    c.t_max = 20000;
    c.pruning.start_t_env = 10000;
    c.exploration.epsilon_anneal_t_env = 5000;
    c.evaluation.test_interval = 2000;
    c.log_interval_t_env = 2000;
    c.learner.target_update_interval_episodes = 200;
  }
}

}  // namespace

std::vector<PresetInfo> ListPresets() {
  std::vector<PresetInfo> out;
  for (const PresetDef& p : kPresets) out.push_back({p.name, p.description});
  return out;
}

absl::StatusOr<RunConfig> PresetConfig(absl::string_view preset, absl::string_view scenario) {
  for (const PresetDef& p : kPresets) {
    if (preset != p.name) continue;
    RunConfig c;  // defaults: the authors' QMIX_CADP + sc2 values (cadp-reference 5.2)
    c.scenario = std::string(scenario);
    c.agent.kind = p.agent;
    c.mixer.name = p.mixer;
    c.pruning.alpha = p.alpha;
    c.t_max = 1050000;
    c.pruning.start_t_env = 700000;
    if (p.algorithm != nullptr) p.algorithm(c);
    if (c.learner.name == "mappo") {
      ApplyMappoScenarioValues(scenario, c);
    } else {
      ApplyScenarioValues(p, scenario, c);
    }
    return c;
  }
  std::vector<std::string> names;
  for (const PresetDef& p : kPresets) names.push_back(p.name);
  return absl::NotFoundError(
      absl::StrCat("unknown preset '", preset, "'; known: ", absl::StrJoin(names, ", ")));
}

}  // namespace cadp
