#include "core/runtime/acting_sessions.h"

#include <algorithm>
#include <set>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/rollout/action_selection.h"
#include "core/util/status_macros.h"

namespace cadp {

// The recurrent state of one (run, environment or session, mode). Rows are (environment, agent):
// N for an environment, B*N for a session.
struct ActingSessions::State {
  explicit State(std::string run_id, std::string env_id, bool session)
      : run_id(std::move(run_id)), env_id(std::move(env_id)), session(session) {}
  const std::string run_id;
  const std::string env_id;  // empty for a session
  const bool session;
  absl::Mutex mu;
  std::vector<float> hidden ABSL_GUARDED_BY(mu);          // [rows, H]; empty before the first step
  std::vector<int32_t> last_actions ABSL_GUARDED_BY(mu);  // [rows], -1 at an episode's start
  uint64_t resets ABSL_GUARDED_BY(mu) = 0;  // an environment's reset count the state belongs to
  absl::Time last_used ABSL_GUARDED_BY(mu);
};

bool ActingSessions::Key::operator<(const Key& other) const {
  return std::tie(run_id, session, id, mode) <
         std::tie(other.run_id, other.session, other.id, other.mode);
}

ActingSessions::ActingSessions(Options options)
    : options_(std::move(options)), rng_(options_.exploration_seed) {}

absl::StatusOr<ActOutput> ActingSessions::Act(const Policy& policy, const ActInput& input) {
  return Step(policy, input, /*advance=*/true);
}

absl::StatusOr<ActOutput> ActingSessions::Attention(const Policy& policy, const ActInput& input) {
  if (!policy.has_attention()) {
    return absl::FailedPreconditionError("attention exists only for CADP agents");
  }
  return Step(policy, input, /*advance=*/false);
}

absl::StatusOr<std::shared_ptr<ActingSessions::State>> ActingSessions::Find(const Key& key,
                                                                            bool create,
                                                                            bool* created) {
  *created = false;
  absl::MutexLock lock(&mu_);
  auto it = states_.find(key);
  if (it != states_.end()) return it->second;
  if (!create) return nullptr;
  if (key.session) {
    int sessions = 0;
    for (const auto& [k, state] : states_) sessions += k.session ? 1 : 0;
    if (sessions >= options_.max_sessions) {
      return absl::ResourceExhaustedError(
          absl::StrCat(sessions, " sessions are open, the limit (", options_.max_sessions,
                       "); close some with CloseSession, or let idle ones expire"));
    }
  }
  auto state =
      std::make_shared<State>(key.run_id, key.session ? std::string() : key.id, key.session);
  states_.emplace(key, state);
  *created = true;
  return state;
}

void ActingSessions::ExpireIdle() {
  const absl::Time now = options_.clock();
  absl::MutexLock lock(&mu_);
  for (auto it = states_.begin(); it != states_.end();) {
    bool expired = false;
    // A state locked now is in use by a call: not idle, whatever its last_used says.
    if (it->first.session && it->second->mu.TryLock()) {
      expired = now - it->second->last_used > options_.session_ttl;
      it->second->mu.Unlock();
    }
    it = expired ? states_.erase(it) : std::next(it);
  }
}

void ActingSessions::Sweep(const GonePredicate& gone) {
  ExpireIdle();
  const absl::Time now = options_.clock();
  std::vector<std::pair<Key, std::shared_ptr<State>>> candidates;
  {
    absl::MutexLock lock(&mu_);
    // The lookups behind `gone` take other objects' locks: a full pass at most once a second.
    if (now - last_full_sweep_ < absl::Seconds(1)) return;
    last_full_sweep_ = now;
    candidates.assign(states_.begin(), states_.end());
  }
  std::vector<Key> dropped;
  for (const auto& [key, state] : candidates) {
    if (gone(state->run_id, state->env_id)) dropped.push_back(key);
  }
  if (dropped.empty()) return;
  absl::MutexLock lock(&mu_);
  for (const Key& key : dropped) states_.erase(key);
}

absl::Status ActingSessions::CloseSession(const std::string& run_id,
                                          const std::string& session_id) {
  absl::MutexLock lock(&mu_);
  size_t erased = 0;
  for (ExecutionMode mode : {ExecutionMode::kCentralized, ExecutionMode::kDecentralized}) {
    erased += states_.erase(Key{run_id, true, session_id, mode});
  }
  if (erased == 0) {
    return absl::NotFoundError(
        absl::StrCat("unknown or expired session '", session_id, "' of run ", run_id));
  }
  return absl::OkStatus();
}

int ActingSessions::size() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(states_.size());
}

int ActingSessions::sessions() const {
  absl::MutexLock lock(&mu_);
  int sessions = 0;
  for (const auto& [key, state] : states_) sessions += key.session ? 1 : 0;
  return sessions;
}

absl::StatusOr<ActOutput> ActingSessions::Step(const Policy& policy, const ActInput& in,
                                               bool advance) {
  // Expired sessions on every call: their TTL is a promise, whoever sweeps.
  ExpireIdle();
  if (in.mode == ExecutionMode::kCentralized && !policy.has_attention()) {
    return absl::FailedPreconditionError(
        "centralized execution needs a CADP agent; this run's agent acts decentralized only");
  }
  if (!(in.epsilon >= 0 && in.epsilon <= 1)) {  // NaN fails both
    return absl::InvalidArgumentError("epsilon must be in [0, 1]");
  }
  const ActionSelection selection = in.selection.value_or(
      policy.output() == ActionOutput::kLogits ? ActionSelection::kSample
                                               : ActionSelection::kEpsilonGreedy);
  if (in.epsilon > 0 && selection != ActionSelection::kEpsilonGreedy) {
    return absl::InvalidArgumentError(
        "epsilon applies to epsilon-greedy action selection only");
  }
  if (in.return_q_values && policy.output() != ActionOutput::kValues) {
    return absl::FailedPreconditionError(
        "this run's policy outputs logits, not Q-values; ask for action_probs");
  }
  const bool has_envs = !in.env_ids.empty(), has_session = !in.session_id.empty();
  if (has_envs == has_session) {
    return absl::InvalidArgumentError(
        "give either env_ids (server-owned environments) or session_id with observations");
  }
  if (has_envs && in.reset) {
    return absl::InvalidArgumentError(
        "reset applies to sessions; reset environments with "
        "EnvironmentService.ResetEnvironments");
  }
  const int n = policy.n_agents(), o = policy.obs_size(), a = policy.n_actions();
  const int h = policy.hidden_size();
  const size_t per_env = static_cast<size_t>(n) * o;
  if (in.observations.empty() || in.observations.size() % per_env != 0) {
    return absl::InvalidArgumentError(absl::StrCat("observations: [B, ", n, ", ", o,
                                                   "] with B >= 1 for this run's agents, got ",
                                                   in.observations.size(), " values"));
  }
  const int b = static_cast<int>(in.observations.size() / per_env);
  if (has_envs) {
    if (in.env_ids.size() != static_cast<size_t>(b) || in.env_resets.size() != in.env_ids.size()) {
      return absl::InvalidArgumentError(absl::StrCat(in.env_ids.size(), " env_ids with ",
                                                     in.env_resets.size(), " reset counts for ", b,
                                                     " environments of observations"));
    }
    std::set<std::string> unique(in.env_ids.begin(), in.env_ids.end());
    if (unique.size() != in.env_ids.size()) {
      return absl::InvalidArgumentError("env_ids: each environment at most once");
    }
  }
  const size_t rows = static_cast<size_t>(b) * n;
  std::vector<uint8_t> avail = in.avail_actions;
  if (avail.empty()) {
    avail.assign(rows * a, 1);
  } else if (avail.size() != rows * a) {
    return absl::InvalidArgumentError(
        absl::StrCat("avail_actions: [", b, ", ", n, ", ", a, "], got ", avail.size(), " values"));
  }
  for (size_t row = 0; row < rows; ++row) {
    if (std::none_of(&avail[row * a], &avail[row * a] + a, [](uint8_t m) { return m != 0; })) {
      return absl::InvalidArgumentError(absl::StrCat(
          "avail_actions: agent ", row % n, " of environment ", row / n, " has no action"));
    }
  }

  // One state per environment, or one for the session's B environments.
  std::vector<Key> keys;
  if (has_envs) {
    for (const std::string& id : in.env_ids) keys.push_back(Key{in.run_id, false, id, in.mode});
  } else {
    keys.push_back(Key{in.run_id, true, in.session_id, in.mode});
  }
  // Attention opens a missing session (zero state) rather than refusing it: asking what the
  // agents would attend to at an episode's start is a fair question.
  const bool create = has_envs || in.reset || !advance;
  std::vector<std::shared_ptr<State>> states;
  std::vector<bool> created;
  for (const Key& key : keys) {
    bool made = false;
    ASSIGN_OR_RETURN(std::shared_ptr<State> state, Find(key, create, &made));
    if (state == nullptr) {
      return absl::NotFoundError(absl::StrCat("unknown or expired session '", in.session_id,
                                              "'; start one with reset=true"));
    }
    states.push_back(std::move(state));
    created.push_back(made);
  }
  std::vector<size_t> order(states.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t x, size_t y) { return keys[x] < keys[y]; });
  for (size_t i : order) states[i]->mu.Lock();
  struct Unlock {
    std::vector<std::shared_ptr<State>>& states;
    ~Unlock() {
      for (auto& state : states) state->mu.Unlock();
    }
  } unlock{states};

  const size_t rows_per_state = has_envs ? static_cast<size_t>(n) : rows;
  const absl::Time now = options_.clock();
  for (size_t i = 0; i < states.size(); ++i) {
    State& st = *states[i];
    st.last_used = now;
    const bool fresh = st.hidden.size() != rows_per_state * h;
    if (has_session && !in.reset && fresh && !created[i]) {
      return absl::InvalidArgumentError(
          absl::StrCat("session '", in.session_id, "' holds ", st.last_actions.size() / n,
                       " environments, the observations ", b, "; send reset=true to start over"));
    }
    // A new state, a reset request, or an environment reset since the last call: a new
    // episode with zero recurrent state and no last actions.
    if (fresh || in.reset || (has_envs && st.resets != in.env_resets[i])) {
      st.hidden.assign(rows_per_state * h, 0.0f);
      st.last_actions.assign(rows_per_state, -1);
      st.resets = has_envs ? in.env_resets[i] : 0;
    }
  }
  std::vector<float> hidden_in(rows * h), hidden_out(rows * h), q(rows * a);
  std::vector<int32_t> last_actions(rows);
  for (size_t i = 0; i < states.size(); ++i) {
    std::copy(states[i]->hidden.begin(), states[i]->hidden.end(),
              hidden_in.begin() + i * rows_per_state * h);
    std::copy(states[i]->last_actions.begin(), states[i]->last_actions.end(),
              last_actions.begin() + i * rows_per_state);
  }
  ActOutput out;
  out.batch = b;
  const bool want_confidence = (in.return_confidence || !advance) && policy.has_attention();
  if (want_confidence) {
    out.confidence.resize(static_cast<size_t>(b) * policy.attention_heads() * n * n);
  }
  RETURN_IF_ERROR(policy.Step(in.mode, in.observations, last_actions, hidden_in,
                              absl::MakeSpan(hidden_out), absl::MakeSpan(q),
                              absl::MakeSpan(out.confidence), avail));
  if (!advance) return out;

  out.actions.resize(rows);
  const ActionSelector selector{selection, in.epsilon};
  {
    absl::MutexLock lock(&rng_mu_);
    // Greedy requests draw nothing from the shared stream (epsilon-greedy at 0 draws, unused).
    const bool draws = selector.draws() &&
                       !(selection == ActionSelection::kEpsilonGreedy && in.epsilon == 0);
    Rng none(0);
    for (size_t r = 0; r < rows; ++r) {
      out.actions[r] = selector.Select(&q[r * a], &avail[r * a], a, draws ? rng_ : none);
    }
  }
  if (in.return_action_probs) {
    out.action_probs.resize(rows * a);
    for (size_t r = 0; r < rows; ++r) {
      selector.Probabilities(&q[r * a], &avail[r * a], a, &out.action_probs[r * a]);
    }
  }
  for (size_t i = 0; i < states.size(); ++i) {
    std::copy_n(hidden_out.begin() + i * rows_per_state * h, rows_per_state * h,
                states[i]->hidden.begin());
    std::copy_n(out.actions.begin() + i * rows_per_state, rows_per_state,
                states[i]->last_actions.begin());
  }
  if (in.return_q_values) out.q_values = std::move(q);
  return out;
}

}  // namespace cadp
