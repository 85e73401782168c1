#include "server/environment_pool.h"

#include <algorithm>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

// Locks a batch of handles in id order (a global order, so concurrent batches cannot deadlock).
class BatchLock {
 public:
  explicit BatchLock(const std::vector<std::shared_ptr<EnvironmentHandle>>& handles)
      : order_(handles) {
    std::sort(order_.begin(), order_.end(),
              [](const auto& a, const auto& b) { return a->env_id < b->env_id; });
    for (auto& h : order_) h->mu.Lock();
  }
  ~BatchLock() {
    for (auto it = order_.rbegin(); it != order_.rend(); ++it) (*it)->mu.Unlock();
  }
  BatchLock(const BatchLock&) = delete;
  BatchLock& operator=(const BatchLock&) = delete;

 private:
  std::vector<std::shared_ptr<EnvironmentHandle>> order_;
};

bool SameLayout(const EnvironmentSpec& a, const EnvironmentSpec& b) {
  return a.n_agents == b.n_agents && a.n_actions == b.n_actions && a.obs_size == b.obs_size &&
         a.state_size == b.state_size;
}

// Fills the observation, state and mask rows of environment `i` of the batch.
void WriteRow(const Environment& env, size_t i, EnvironmentBatchData& out) {
  const EnvironmentSpec& s = out.spec;
  const size_t obs = static_cast<size_t>(s.n_agents) * s.obs_size;
  const size_t avail = static_cast<size_t>(s.n_agents) * s.n_actions;
  env.WriteObservations(absl::MakeSpan(out.observations).subspan(i * obs, obs));
  env.WriteState(absl::MakeSpan(out.state).subspan(i * s.state_size, s.state_size));
  env.WriteAvailActions(absl::MakeSpan(out.avail_actions).subspan(i * avail, avail));
}

absl::StatusOr<EnvironmentBatchData> StartBatch(
    absl::Span<const std::string> env_ids,
    const std::vector<std::shared_ptr<EnvironmentHandle>>& handles)
    ABSL_NO_THREAD_SAFETY_ANALYSIS {  // callers hold every handle's lock (BatchLock)
  EnvironmentBatchData out;
  out.env_ids.assign(env_ids.begin(), env_ids.end());
  out.spec = handles[0]->env->spec();
  for (const auto& h : handles) {
    if (!SameLayout(h->env->spec(), out.spec)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "environments ", handles[0]->env_id, " (", handles[0]->scenario, ") and ", h->env_id,
          " (", h->scenario, ") have different sizes and cannot be batched in one call"));
    }
  }
  const size_t b = handles.size();
  const EnvironmentSpec& s = out.spec;
  out.observations.resize(b * s.n_agents * s.obs_size);
  out.state.resize(b * s.state_size);
  out.avail_actions.resize(b * s.n_agents * s.n_actions);
  out.results.resize(b);
  return out;
}

void RecordFrame(EnvironmentHandle& h) ABSL_EXCLUSIVE_LOCKS_REQUIRED(h.mu) {
  if (!h.record_frames) return;
  if (std::optional<Frame> f = h.env->CurrentFrame()) h.frames.push_back(std::move(*f));
}

}  // namespace

absl::StatusOr<EnvironmentPool::Created> EnvironmentPool::Create(
    const std::string& scenario, int count, uint64_t seed,
    const std::map<std::string, std::string>& options, bool record_frames) {
  if (count < 1) {
    return absl::InvalidArgumentError(absl::StrCat("count must be at least 1, got ", count));
  }
  {
    absl::MutexLock lock(&mu_);
    if (static_cast<int64_t>(handles_.size()) + count > max_environments_) {
      return absl::ResourceExhaustedError(
          absl::StrCat("creating ", count, " environments would exceed the server's limit of ",
                       max_environments_, " (", handles_.size(),
                       " open); close some with CloseEnvironments or raise --max_environments"));
    }
  }
  // Build outside the pool lock: creating a large scenario may take a moment.
  std::vector<std::shared_ptr<EnvironmentHandle>> made;
  const EnvironmentOptions env_options(options);
  for (int i = 0; i < count; ++i) {
    auto h = std::make_shared<EnvironmentHandle>();
    ASSIGN_OR_RETURN(std::unique_ptr<Environment> env,
                     MakeEnvironment(scenario, env_options, seed + i));
    h->scenario = scenario;
    h->seed = seed + i;
    h->options = options;
    h->record_frames = record_frames;
    absl::MutexLock lock(&h->mu);
    h->env = std::move(env);
    made.push_back(std::move(h));
  }
  Created created;
  {
    absl::MutexLock lock(&mu_);
    // Checked again: another call may have created environments meanwhile.
    if (static_cast<int64_t>(handles_.size()) + count > max_environments_) {
      return absl::ResourceExhaustedError(
          absl::StrCat("creating ", count, " environments would exceed the server's limit of ",
                       max_environments_, " (", handles_.size(), " open)"));
    }
    for (auto& h : made) {
      h->env_id = absl::StrCat("env-", next_id_++);
      created.env_ids.push_back(h->env_id);
      handles_.emplace(h->env_id, h);
    }
  }
  absl::MutexLock lock(&made[0]->mu);
  created.spec = made[0]->env->spec();
  return created;
}

absl::StatusOr<EnvironmentObservations> EnvironmentPool::Observe(
    absl::Span<const std::string> env_ids) const {
  ASSIGN_OR_RETURN(auto handles, Find(env_ids));
  EnvironmentObservations out;
  for (size_t e = 0; e < handles.size(); ++e) {
    EnvironmentHandle& env = *handles[e];
    absl::MutexLock lock(&env.mu);
    const EnvironmentSpec& s = env.env->spec();
    if (e == 0) {
      out.scenario = env.scenario;
      out.spec = s;
      out.observations.resize(handles.size() * s.n_agents * s.obs_size);
      out.avail_actions.resize(handles.size() * s.n_agents * s.n_actions);
    } else if (s.n_agents != out.spec.n_agents || s.obs_size != out.spec.obs_size ||
               s.n_actions != out.spec.n_actions) {
      return absl::InvalidArgumentError(absl::StrCat("environment ", env.env_id, " (", env.scenario,
                                                     ") has other sizes than ", env_ids[0], " (",
                                                     out.scenario, ")"));
    }
    if (env.env->needs_reset()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "environment ", env.env_id, " must be reset (ResetEnvironments) before acting"));
    }
    const size_t obs = static_cast<size_t>(s.n_agents) * s.obs_size;
    const size_t avail = static_cast<size_t>(s.n_agents) * s.n_actions;
    env.env->WriteObservations(absl::MakeSpan(out.observations).subspan(e * obs, obs));
    env.env->WriteAvailActions(absl::MakeSpan(out.avail_actions).subspan(e * avail, avail));
    out.resets.push_back(env.resets);
  }
  return out;
}

absl::StatusOr<std::vector<std::shared_ptr<EnvironmentHandle>>> EnvironmentPool::Find(
    absl::Span<const std::string> env_ids) const {
  if (env_ids.empty()) return absl::InvalidArgumentError("env_ids is empty");
  std::vector<std::shared_ptr<EnvironmentHandle>> out;
  out.reserve(env_ids.size());
  absl::flat_hash_set<std::string> seen;
  absl::MutexLock lock(&mu_);
  for (const std::string& id : env_ids) {
    auto it = handles_.find(id);
    if (it == handles_.end()) {
      return absl::NotFoundError(absl::StrCat("unknown environment id '", id, "'"));
    }
    if (!seen.insert(id).second) {
      return absl::InvalidArgumentError(absl::StrCat("environment ", id, " appears twice"));
    }
    out.push_back(it->second);
  }
  return out;
}

absl::StatusOr<EnvironmentBatchData> EnvironmentPool::Reset(absl::Span<const std::string> env_ids,
                                                            absl::Span<const uint64_t> seeds) {
  ASSIGN_OR_RETURN(auto handles, Find(env_ids));
  if (!seeds.empty() && seeds.size() != handles.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("seeds must be empty or one per environment: ", seeds.size(), " seeds for ",
                     handles.size(), " environments"));
  }
  BatchLock lock(handles);
  ASSIGN_OR_RETURN(EnvironmentBatchData out, StartBatch(env_ids, handles));
  for (size_t i = 0; i < handles.size(); ++i) {
    EnvironmentHandle& h = *handles[i];
    h.mu.AssertHeld();
    if (seeds.empty()) {
      h.env->Reset();
    } else {
      h.env->Reset(seeds[i]);
    }
    if (absl::Status health = h.env->health(); !health.ok()) {  // a hosted env lost its host
      return absl::Status(health.code(),
                          absl::StrCat("environment ", h.env_id, ": ", health.message()));
    }
    h.episode_return = 0;
    h.resets++;
    h.frames.clear();
    RecordFrame(h);
    WriteRow(*h.env, i, out);
  }
  return out;
}

absl::StatusOr<EnvironmentBatchData> EnvironmentPool::Step(absl::Span<const std::string> env_ids,
                                                           absl::Span<const int32_t> actions) {
  ASSIGN_OR_RETURN(auto handles, Find(env_ids));
  BatchLock lock(handles);
  ASSIGN_OR_RETURN(EnvironmentBatchData out, StartBatch(env_ids, handles));
  const size_t n = out.spec.n_agents;
  if (actions.size() != handles.size() * n) {
    return absl::InvalidArgumentError(absl::StrCat("expected ", handles.size() * n, " actions (",
                                                   handles.size(), " environments x ", n,
                                                   " agents, env-major), got ", actions.size()));
  }
  // Check all, then step all: a bad request changes no environment.
  for (size_t i = 0; i < handles.size(); ++i) {
    EnvironmentHandle& h = *handles[i];
    h.mu.AssertHeld();
    if (absl::Status st = h.env->CheckActions(actions.subspan(i * n, n)); !st.ok()) {
      return absl::Status(st.code(), absl::StrCat("environment ", h.env_id, ": ", st.message()));
    }
  }
  for (size_t i = 0; i < handles.size(); ++i) {
    EnvironmentHandle& h = *handles[i];
    h.mu.AssertHeld();
    absl::StatusOr<StepResult> stepped = h.env->Step(actions.subspan(i * n, n));
    if (!stepped.ok()) {  // a hosted env's fault; built-in ones passed CheckActions
      return absl::Status(stepped.status().code(), absl::StrCat("environment ", h.env_id, ": ",
                                                                stepped.status().message()));
    }
    const StepResult& r = *stepped;
    h.counters.steps++;
    h.episode_return += r.reward;
    if (r.terminated || r.truncated) {
      h.counters.episodes++;
      h.counters.wins += r.info.Won(h.env->spec()) ? 1 : 0;
      h.counters.return_sum += h.episode_return;
    }
    RecordFrame(h);
    WriteRow(*h.env, i, out);
    out.results[i] = r;
  }
  return out;
}

absl::StatusOr<std::pair<std::vector<Frame>, bool>> EnvironmentPool::Frames(
    const std::string& env_id) const {
  ASSIGN_OR_RETURN(auto handles, Find({env_id}));
  absl::MutexLock lock(&handles[0]->mu);
  return std::make_pair(handles[0]->frames,
                        handles[0]->env->needs_reset() && handles[0]->env->episode_step() > 0);
}

absl::StatusOr<std::vector<EnvironmentListing>> EnvironmentPool::List(
    absl::Span<const std::string> env_ids) const {
  std::vector<std::shared_ptr<EnvironmentHandle>> handles;
  if (env_ids.empty()) {
    absl::MutexLock lock(&mu_);
    for (const auto& [id, h] : handles_) handles.push_back(h);
  } else {
    ASSIGN_OR_RETURN(handles, Find(env_ids));
  }
  std::vector<EnvironmentListing> out;
  for (const auto& h : handles) {
    EnvironmentListing l;
    l.env_id = h->env_id;
    l.scenario = h->scenario;
    l.seed = h->seed;
    l.options = h->options;
    l.record_frames = h->record_frames;
    absl::MutexLock lock(&h->mu);
    l.episode_step = h->env->episode_step();
    l.needs_reset = h->env->needs_reset();
    l.counters = h->counters;
    out.push_back(std::move(l));
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    // Numeric order of "env-<n>" ids.
    return a.env_id.size() != b.env_id.size() ? a.env_id.size() < b.env_id.size()
                                              : a.env_id < b.env_id;
  });
  return out;
}

absl::StatusOr<int> EnvironmentPool::Close(absl::Span<const std::string> env_ids) {
  if (env_ids.empty()) return absl::InvalidArgumentError("env_ids is empty");
  absl::MutexLock lock(&mu_);
  for (const std::string& id : env_ids) {
    if (!handles_.contains(id)) {
      return absl::NotFoundError(absl::StrCat("unknown environment id '", id, "'"));
    }
  }
  int closed = 0;
  for (const std::string& id : env_ids) closed += handles_.erase(id);
  return closed;
}

int EnvironmentPool::size() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(handles_.size());
}

}  // namespace cadp
