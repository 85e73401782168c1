// Environment: one multi-agent episode-based environment with SMAC's API, in C++.
//
// An Environment has a fixed number of agents N, each choosing one of A discrete actions per step.
// After Reset(), Observations [N x obs_size], State [state_size] and AvailActions [N x A] (0/1)
// describe the current step; Step(actions) advances it with one action per agent and returns the
// team reward. Dead agents keep their slot; only action 0 (no-op) is available to them.
//
// Time limits follow SMAC (design section 2): when the episode reaches spec().episode_limit
// without a natural end, `terminated` is true (and `truncated`, our own flag for "the limit
// ended it"), and info.episode_limit is true only if the scenario was created with
// `continuing_episode`, as SMAC's info dict. Learners store terminated && !info.episode_limit, as
// PyMARL's runner does: a timeout is bootstrapped through with continuing_episode, never without.
//
// Determinism: an environment created with seed s replays the same episodes for the same actions.
// Reset(seed) restarts its random stream at `seed`; Reset() continues it.
//
// Faults: an environment backed by another process (core/envs/remote/, a client-hosted one) can
// lose its host or receive a malformed reply. It then reports the fault from health(), Step()
// returns that status and the episode is over (needs_reset); a caller drops the episode. Built-in
// environments never fault. A fault status is UNAVAILABLE and IsEnvironmentFault() is true of it.
//
// Thread-safety: external synchronization required (the server holds one mutex per environment).
//
// Example:
//   ASSIGN_OR_RETURN(auto env, MakeEnvironment("matrix/penalty", {}, /*seed=*/1));
//   env->Reset();
//   std::vector<float> obs(env->spec().n_agents * env->spec().obs_size);
//   env->WriteObservations(absl::MakeSpan(obs));
//   ASSIGN_OR_RETURN(StepResult r, env->Step({0, 2}));
#ifndef CADP_CORE_ENVS_ENVIRONMENT_H_
#define CADP_CORE_ENVS_ENVIRONMENT_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "core/envs/spec.h"
#include "core/util/rng.h"

namespace cadp {

// Per-step information, SMAC's info dict: the family's own values, named by its
// spec().step_info_keys, and what every environment reports.
struct StepInfo {
  // One per spec().step_info_keys, in that order; held inline (a family reports a few), so a
  // step allocates nothing.
  absl::InlinedVector<double, 8> values;
  bool episode_limit = false;  // hit the time limit with continuing_episode (SMAC's info)
  int episode_step = 0;        // steps taken in this episode, including this one

  // The value named `key`, or `fallback` when the family has no such key.
  double Value(const EnvironmentSpec& spec, absl::string_view key, double fallback = 0) const;
  // Whether this step won the episode (spec.win_key's value is nonzero).
  bool Won(const EnvironmentSpec& spec) const {
    return !spec.win_key.empty() && Value(spec, spec.win_key) != 0;
  }
};

struct StepResult {
  float reward = 0.0f;
  bool terminated = false;
  bool truncated = false;
  StepInfo info;
};

// One unit in a recorded frame (for rendering battles). Team 0 = allies (agents), 1 = enemies.
struct UnitFrame {
  int team = 0;
  std::string unit_type;
  float x = 0, y = 0;
  float health = 0, health_max = 0;
  float shield = 0, shield_max = 0;
  bool alive = false;
  int target = -1;  // index into Frame::units of the unit it attacks or heals, -1 for none
};

struct Frame {
  int episode_step = 0;
  float map_width = 0, map_height = 0;
  std::vector<UnitFrame> units;
};

// An UNAVAILABLE status marked as an environment fault (see the header comment): what
// Environment::health() reports, so that a training run can tell a lost host (pause, resume when it
// returns) from a bug (fail).
absl::Status EnvironmentFault(absl::string_view message);
// Whether `status` came from EnvironmentFault().
bool IsEnvironmentFault(const absl::Status& status);

class Environment {
 public:
  virtual ~Environment() = default;
  Environment(const Environment&) = delete;
  Environment& operator=(const Environment&) = delete;

  virtual const EnvironmentSpec& spec() const = 0;

  // Starts a new episode. With a seed, the random stream restarts there; without, it continues.
  void Reset(std::optional<uint64_t> seed = std::nullopt);

  // OK unless the environment has faulted (see the header comment); after Reset() a caller checks
  // it before reading the step. Reset() retries: it clears a fault that the next episode does not
  // meet again.
  virtual absl::Status health() const { return absl::OkStatus(); }

  // Advances one step with one action per agent (actions.size() == n_agents).
  // Errors (the environment is left unchanged unless it faulted):
  //   UNAVAILABLE (IsEnvironmentFault) - the environment faulted during the step; the episode is
  //                      over and the step's results are meaningless;
  //   FAILED_PRECONDITION - never reset, or the episode already ended (call Reset);
  //   INVALID_ARGUMENT - wrong number of actions, an action out of [0, n_actions), or an action
  //                      not available to its agent (the message names agent, action and mask).
  absl::StatusOr<StepResult> Step(absl::Span<const int32_t> actions);

  // The checks of Step() without stepping: OK when Step(actions) would succeed. Lets a caller that
  // steps several environments together reject a batch before changing any of them.
  absl::Status CheckActions(absl::Span<const int32_t> actions) const;

  // Current step's observations, row-major [n_agents x obs_size], into `out` (exactly that size).
  virtual void WriteObservations(absl::Span<float> out) const = 0;
  // Current global state [state_size].
  virtual void WriteState(absl::Span<float> out) const = 0;
  // Current availability mask [n_agents x n_actions], 1 = available.
  virtual void WriteAvailActions(absl::Span<uint8_t> out) const = 0;

  // The current step as a frame of units, or nullopt for environments without units.
  virtual std::optional<Frame> CurrentFrame() const { return std::nullopt; }

  // Convenience copies of the Write* results (allocate; not for hot paths).
  std::vector<float> Observations() const;
  std::vector<float> State() const;
  std::vector<uint8_t> AvailActions() const;

  // The random stream's state, so a training run's checkpoint can continue the same episodes.
  Rng::State random_state() const { return rng_.state(); }
  void set_random_state(const Rng::State& state) { rng_.set_state(state); }

  bool needs_reset() const { return needs_reset_; }
  int episode_step() const { return episode_step_; }

 protected:
  explicit Environment(uint64_t seed, bool continuing_episode = false)
      : rng_(seed), continuing_episode_(continuing_episode) {}

  // Starts an episode using rng() for any randomness.
  virtual void DoReset() = 0;
  // Applies actions that Step() has validated. Returns the reward, `terminated` for a natural end
  // (win, loss, the game's own end) and the info counters; Step() applies the time limit.
  virtual StepResult DoStep(absl::Span<const int32_t> actions) = 0;
  // Whether `action` is available to `agent` now; Step() validates with it.
  virtual bool IsActionAvailable(int agent, int action) const = 0;

  Rng& rng() { return rng_; }
  // The seed of the Reset() that DoReset() is serving, if one was given.
  std::optional<uint64_t> reset_seed() const { return reset_seed_; }

 private:
  Rng rng_;
  bool continuing_episode_;
  bool needs_reset_ = true;
  int episode_step_ = 0;
  std::optional<uint64_t> reset_seed_;
};

}  // namespace cadp

#endif  // CADP_CORE_ENVS_ENVIRONMENT_H_
