#include "core/rollout/episode_runner.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "core/rollout/action_selection.h"
#include "core/util/logging.h"

namespace cadp {

EpisodeRunner::EpisodeRunner(std::vector<std::unique_ptr<Environment>> envs)
    : envs_(std::move(envs)) {
  CADP_CHECK(!envs_.empty());
}

absl::StatusOr<std::vector<EpisodeSummary>> EpisodeRunner::Run(const Policy& policy,
                                                               ExecutionMode mode,
                                                               const ActionSelector& selector,
                                                               Rng& rng,
                                                               std::vector<EpisodeBatch>* records,
                                                               std::vector<EpisodeTrace>* traces) {
  const EnvironmentSpec& s = spec();
  const size_t k = envs_.size(), n = s.n_agents, o = s.obs_size, a = s.n_actions;
  const size_t h = policy.hidden_size();
  const size_t heads = policy.has_attention() ? policy.attention_heads() : 0;
  obs_.resize(k * n * o);
  avail_.resize(k * n * a);
  q_.resize(k * n * a);
  hidden_.assign(k * n * h, 0.0f);
  last_actions_.assign(k * n, -1);
  actions_.resize(k * n);
  const bool want_confidence = traces != nullptr && heads > 0;
  confidence_.resize(want_confidence ? k * heads * n * n : 0);

  std::vector<EpisodeSummary> out(k);
  std::vector<bool> running(k, true);
  for (size_t e = 0; e < k; ++e) {
    envs_[e]->Reset();
    // A hosted environment that lost its host (core/envs/remote/): nothing of this iteration
    // is kept, and the caller sees the fault.
    if (absl::Status fault = envs_[e]->health(); !fault.ok()) return fault;
    if (traces != nullptr) {
      (*traces)[e] = EpisodeTrace();
      if (auto f = envs_[e]->CurrentFrame()) (*traces)[e].frames.push_back(std::move(*f));
    }
  }
  size_t remaining = k;
  for (int t = 0; remaining > 0; ++t) {
    for (size_t e = 0; e < k; ++e) {
      // Finished environments keep their last observation; their outputs are ignored.
      if (!running[e]) continue;
      envs_[e]->WriteObservations(absl::MakeSpan(obs_).subspan(e * n * o, n * o));
      envs_[e]->WriteAvailActions(absl::MakeSpan(avail_).subspan(e * n * a, n * a));
    }
    if (absl::Status st = policy.Step(mode, obs_, last_actions_, hidden_, absl::MakeSpan(hidden_),
                                      absl::MakeSpan(q_), absl::MakeSpan(confidence_), avail_);
        !st.ok()) {
      return st;
    }
    for (size_t e = 0; e < k; ++e) {
      if (!running[e]) continue;
      for (size_t i = 0; i < n; ++i) {
        actions_[e * n + i] =
            selector.Select(&q_[(e * n + i) * a], &avail_[(e * n + i) * a], a, rng);
      }
      Environment& env = *envs_[e];
      if (records != nullptr) {
        EpisodeBatch& r = (*records)[e];
        std::copy_n(&obs_[e * n * o], n * o, &r.obs[t * n * o]);
        env.WriteState(absl::MakeSpan(r.state).subspan(t * s.state_size, s.state_size));
        std::copy_n(&avail_[e * n * a], n * a, &r.avail_actions[t * n * a]);
        std::copy_n(&actions_[e * n], n, &r.actions[t * n]);
      }
      auto step = env.Step(absl::MakeConstSpan(&actions_[e * n], n));
      if (!step.ok()) {
        if (IsEnvironmentFault(step.status())) return step.status();  // the episode is dropped
        return absl::InternalError(
            absl::StrCat("the runner chose an invalid action: ", step.status().message()));
      }
      std::copy_n(&actions_[e * n], n, &last_actions_[e * n]);
      EpisodeSummary& summary = out[e];
      summary.episode_return += step->reward;
      summary.length = t + 1;
      if (traces != nullptr) {
        EpisodeTrace& tr = (*traces)[e];
        tr.actions.insert(tr.actions.end(), &actions_[e * n], &actions_[e * n] + n);
        if (want_confidence) {
          tr.confidence.insert(tr.confidence.end(), &confidence_[e * heads * n * n],
                               &confidence_[(e + 1) * heads * n * n]);
        }
        if (auto f = env.CurrentFrame()) tr.frames.push_back(std::move(*f));
      }
      const bool done = step->terminated;
      if (records != nullptr) {
        EpisodeBatch& r = (*records)[e];
        r.reward[t] = step->reward;
        // PyMARL's runner: terminated != episode_limit (a continuing timeout is bootstrapped).
        r.terminated[t] = step->terminated && !step->info.episode_limit ? 1 : 0;
        r.filled[t] = 1;
        if (done) {
          // Slot t+1 holds the final observation for bootstrapping.
          const size_t next = t + 1;
          env.WriteObservations(absl::MakeSpan(r.obs).subspan(next * n * o, n * o));
          env.WriteState(absl::MakeSpan(r.state).subspan(next * s.state_size, s.state_size));
          env.WriteAvailActions(absl::MakeSpan(r.avail_actions).subspan(next * n * a, n * a));
        }
      }
      if (done) {
        summary.battle_won = step->info.Won(env.spec());
        summary.final_info = step->info.values;
        running[e] = false;
        --remaining;
      }
    }
  }
  return out;
}

}  // namespace cadp
