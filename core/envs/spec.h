// EnvironmentSpec: the sizes and names of an environment, apart from the Environment interface,
// so that mixers, learners and acting code that only need the shapes do not depend on stepping.
#ifndef CADP_CORE_ENVS_SPEC_H_
#define CADP_CORE_ENVS_SPEC_H_

#include <string>
#include <vector>

namespace cadp {

// Sizes and names of an environment, as PyMARL's get_env_info() plus feature names.
struct EnvironmentSpec {
  int n_agents = 0;
  int n_actions = 0;
  int obs_size = 0;
  int state_size = 0;
  int episode_limit = 0;
  // Width of each ally's block at the start of the state (PyMARL2's env_info["unit_dim"]; QPLEX
  // reads per-agent unit features from state[:, :n_agents * unit_dim]).
  int unit_dim = 0;
  std::vector<std::string> obs_feature_names;    // obs_size entries
  std::vector<std::string> state_feature_names;  // state_size entries
  std::vector<std::string> action_names;         // n_actions entries
  // The names of the per-step info values the family reports (StepInfo::values, in this order):
  // SMAC's battle_won, dead_allies, dead_enemies for combat; none for the matrix games.
  std::vector<std::string> step_info_keys;
  // The step_info key whose nonzero value on an episode's last step means the episode was won
  // (SMAC's battle_won): the win rates of training and evaluation. Empty: never won.
  std::string win_key;
};

}  // namespace cadp

#endif  // CADP_CORE_ENVS_SPEC_H_
