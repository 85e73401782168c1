// EpisodeRunner: plays one episode in each of k environments at once with an agent policy
// (PyMARL's episode/parallel runner, design section 2 and cadp-reference section 3.5).
//
// Every step the runner builds the agents' inputs from the environments, runs one batched
// Policy::Step over all k environments, picks actions over avail_actions with an action-selection
// strategy (epsilon-greedy for the Q-learners: a uniformly random available action with
// probability epsilon, else the greedy one; sampling for policy-gradient agents), and steps the
// environments that are still running. Transitions go into one-episode records in the replay
// buffer's layout (ReplayBuffer::NewEpisode); test episodes pass no records.
//
// Not thread-safe: one runner per thread (it owns its environments and scratch buffers).
//
// Example:
//   EpisodeRunner runner(std::move(envs));
//   ASSIGN_OR_RETURN(auto episodes, runner.Run(*policy, ExecutionMode::kCentralized, 0.05, rng,
//                                              &records));
#ifndef CADP_CORE_ROLLOUT_EPISODE_RUNNER_H_
#define CADP_CORE_ROLLOUT_EPISODE_RUNNER_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "core/agents/agent_config.h"
#include "core/agents/policy.h"
#include "core/envs/environment.h"
#include "core/envs/episode_batch.h"
#include "core/rollout/action_selection.h"
#include "core/util/rng.h"

namespace cadp {

// What one finished episode did.
struct EpisodeSummary {
  double episode_return = 0;
  bool battle_won = false;  // won, by the spec's win_key (SMAC's battle_won)
  int length = 0;
  // The last step's StepInfo::values (the spec's step_info_keys).
  absl::InlinedVector<double, 8> final_info;
};

// Optional per-step trace of a test episode (Evaluate with record).
struct EpisodeTrace {
  std::vector<Frame> frames;      // the reset frame, then one per step
  std::vector<float> confidence;  // [T, H, N, N] (CADP agents)
  std::vector<int32_t> actions;   // [T, N]
};

class EpisodeRunner {
 public:
  // `envs`: at least one environment, all of one scenario.
  explicit EpisodeRunner(std::vector<std::unique_ptr<Environment>> envs);

  int size() const { return static_cast<int>(envs_.size()); }
  const EnvironmentSpec& spec() const { return envs_[0]->spec(); }
  Environment& env(int i) { return *envs_[i]; }

  // Plays one episode in every environment. `records` (one per environment, from
  // ReplayBuffer::NewEpisode) receive the transitions when given; `traces` receive frames and
  // confidence matrices when given. INTERNAL if an environment rejects a chosen action (a bug);
  // an environment's fault (Environment::health, a lost host) is returned as it is, and the
  // episodes of this call are then incomplete: `records` must not be stored.
  // Actions by `selector` (core/rollout/action_selection.h) over the policy's outputs.
  absl::StatusOr<std::vector<EpisodeSummary>> Run(const Policy& policy, ExecutionMode mode,
                                                  const ActionSelector& selector, Rng& rng,
                                                  std::vector<EpisodeBatch>* records,
                                                  std::vector<EpisodeTrace>* traces = nullptr);
  // Epsilon-greedy (epsilon 0: greedy, still drawing one number per agent step as PyMARL's
  // selector does, so test episodes keep their streams).
  absl::StatusOr<std::vector<EpisodeSummary>> Run(const Policy& policy, ExecutionMode mode,
                                                  double epsilon, Rng& rng,
                                                  std::vector<EpisodeBatch>* records,
                                                  std::vector<EpisodeTrace>* traces = nullptr) {
    return Run(policy, mode, ActionSelector::EpsilonGreedy(epsilon), rng, records, traces);
  }

 private:
  std::vector<std::unique_ptr<Environment>> envs_;
  // Scratch, sized once: [k*N*O], [k*N], [k*N*H], [k*N*A], [k*H*N*N], [k*N*A].
  std::vector<float> obs_, hidden_, q_, confidence_;
  std::vector<int32_t> last_actions_, actions_;
  std::vector<uint8_t> avail_;
};

}  // namespace cadp

#endif  // CADP_CORE_ROLLOUT_EPISODE_RUNNER_H_
