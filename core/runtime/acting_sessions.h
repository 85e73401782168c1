// ActingSessions: acting with a run's Policy snapshot outside the run's own loop (what
// PolicyService.Act and GetAttention do), and the recurrent state such acting needs between calls.
//
// A recurrent agent carries its hidden state and last actions from one step to the next (PyMARL's
// mac.init_hidden at an episode's start, then forward step by step). The run's own runner keeps
// them inside an episode; a caller acting step by step through an API needs them kept for it.
// They are kept per (run, environment or session, mode):
//   - a server-owned environment has one state, which restarts when the environment was reset
//     since the last step (the caller passes the environment's reset count);
//   - a client session holds one state for its B environments, which restarts when a request
//     says `reset` (that also opens the session). Sessions idle longer than `session_ttl` expire
//     (NOT_FOUND afterwards); at most `max_sessions` are open at once (RESOURCE_EXHAUSTED for a
//     new one beyond).
// Environment states go when Sweep's `gone` says their environment or run no longer exists.
// Actions are chosen as the runner chooses them (core/rollout/action_selection.h: epsilon-greedy,
// greedy or sampling over the available actions; by default epsilon-greedy for a policy of
// Q-values and sampling for one of logits), with one exploration stream shared by all callers;
// greedy calls (epsilon-greedy at 0 included) draw nothing from it.
//
// Plain C++: observations arrive decoded, and nothing here knows the wire format.
//
// Thread-safety: safe for concurrent use. Calls on one (run, environment or session, mode) are
// serialized; calls on different ones run in parallel (Policy::Step is const). A call on several
// environments locks their states in key order, so overlapping calls never deadlock.
//
// Example:
//   ActingSessions::Options options;
//   options.session_ttl = absl::Minutes(10);
//   ActingSessions sessions(options);
//   ActInput in;
//   in.run_id = "run-1";
//   in.session_id = "robot-7";
//   in.reset = true;                 // a new episode (and a new session)
//   in.observations = obs;           // [B, N, O] flattened
//   ASSIGN_OR_RETURN(ActOutput out, sessions.Act(*run->policy(), in));
//   // out.actions: B*N, env-major; next step: same session_id, reset = false
#ifndef CADP_CORE_RUNTIME_ACTING_SESSIONS_H_
#define CADP_CORE_RUNTIME_ACTING_SESSIONS_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/agents/policy.h"
#include "core/rollout/action_selection.h"
#include "core/util/rng.h"

namespace cadp {

// One acting request, decoded. Give either env_ids (with env_resets) or session_id.
struct ActInput {
  std::string run_id;
  ExecutionMode mode = ExecutionMode::kDecentralized;
  // Server-owned environments, one recurrent state each, and each one's reset count at the time
  // its observations were read (a different count than last time: a new episode).
  std::vector<std::string> env_ids;
  std::vector<uint64_t> env_resets;
  // Or a client session: one state for all its B environments.
  std::string session_id;
  bool reset = false;  // sessions only: new episodes with zero state; opens the session
  std::vector<float> observations;     // [B, N, obs_size]
  std::vector<uint8_t> avail_actions;  // [B, N, n_actions], 1 = available; empty: all available
  // The strategy; unset: epsilon-greedy (with `epsilon`) for Q-values, sampling for logits.
  std::optional<ActionSelection> selection;
  double epsilon = 0;  // in [0, 1]; epsilon-greedy only
  bool return_q_values = false;      // a policy of Q-values only
  bool return_action_probs = false;  // the distribution the actions were drawn from
  bool return_confidence = false;  // CADP agents only; ignored for others
};

struct ActOutput {
  int batch = 0;                  // B
  std::vector<int32_t> actions;   // [B, N]; empty from Attention
  std::vector<float> q_values;    // [B, N, n_actions], with return_q_values
  std::vector<float> action_probs;  // [B, N, n_actions], with return_action_probs
  std::vector<float> confidence;  // [B, heads, N, N] (the paper's c_ij), when asked
};

class ActingSessions {
 public:
  struct Options {
    absl::Duration session_ttl = absl::Minutes(10);
    int max_sessions = 10000;
    // The time source of the TTL; tests inject one to expire sessions without waiting.
    std::function<absl::Time()> clock = [] { return absl::Now(); };
    uint64_t exploration_seed = 0x5eed;
  };

  explicit ActingSessions(Options options);
  ActingSessions(const ActingSessions&) = delete;
  ActingSessions& operator=(const ActingSessions&) = delete;

  // One step with `policy` (the run's current snapshot): Q-values for the observations from the
  // kept recurrent state, epsilon-greedy actions, and the state advanced by this step.
  // INVALID_ARGUMENT for malformed input (observations not [B, N, O] for this policy, a row of
  // avail_actions with no action, epsilon outside [0, 1] or given to another strategy than
  // epsilon-greedy, return_q_values for a policy of logits, both or neither of env_ids and
  // session_id, reset with env_ids, a duplicate env id, a session held for another B without
  // reset); FAILED_PRECONDITION for centralized mode on a non-CADP agent; NOT_FOUND for an unknown
  // or expired session without reset; RESOURCE_EXHAUSTED for a new session past max_sessions.
  // A refused request leaves every kept state as it was.
  absl::StatusOr<ActOutput> Act(const Policy& policy, const ActInput& input);

  // The confidence matrices the next Act would compute (`confidence` only), without advancing
  // the state. A session that does not exist yet is opened with zero state. Errors as Act, plus
  // FAILED_PRECONDITION for a non-CADP agent (it has no attention).
  absl::StatusOr<ActOutput> Attention(const Policy& policy, const ActInput& input);

  // Forgets a session in both modes; NOT_FOUND when there was none.
  absl::Status CloseSession(const std::string& run_id, const std::string& session_id);

  // Whether gone(run_id, env_id) holds for a state's owner: env_id is empty for a session.
  using GonePredicate = std::function<bool(const std::string& run_id, const std::string& env_id)>;
  // Drops expired sessions (Act and Attention do that too) and, at most once a second, every
  // state that `gone` says has lost its environment or run. `gone` is called without this
  // object's locks held, so it may take the caller's own.
  void Sweep(const GonePredicate& gone);

  // States held now (environments and sessions, all modes), and sessions among them.
  int size() const;
  int sessions() const;

 private:
  struct State;
  struct Key {
    std::string run_id;
    bool session = false;
    std::string id;  // env_id or session_id
    ExecutionMode mode = ExecutionMode::kDecentralized;
    bool operator<(const Key& other) const;
  };

  absl::StatusOr<ActOutput> Step(const Policy& policy, const ActInput& input, bool advance);
  // The state under `key`, made when `create` (RESOURCE_EXHAUSTED for a session past
  // max_sessions); nullptr when absent and not `create`. `created` tells which happened.
  absl::StatusOr<std::shared_ptr<State>> Find(const Key& key, bool create, bool* created);
  void ExpireIdle() ABSL_LOCKS_EXCLUDED(mu_);

  const Options options_;
  mutable absl::Mutex mu_;
  std::map<Key, std::shared_ptr<State>> states_ ABSL_GUARDED_BY(mu_);
  absl::Time last_full_sweep_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  absl::Mutex rng_mu_;
  Rng rng_ ABSL_GUARDED_BY(rng_mu_);
};

}  // namespace cadp

#endif  // CADP_CORE_RUNTIME_ACTING_SESSIONS_H_
