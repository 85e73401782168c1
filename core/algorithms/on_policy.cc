// MAPPO ("mappo": rMAPPO and MAPPO, with or without the CADP-PG actor) as an Algorithm:
// marlbenchmark/on-policy's runner (baselines-vd-pg 1.1). Each iteration steps the E training
// environments rollout_length times whatever the episode boundaries (a finished episode resets
// inside the rollout; its next slot starts with zero hidden states and no last action), acting by
// sampling from the behaviour network's policy (centralized for CADP, cadp-reference 4.4), with
// the critic's value of every slot; then the learner consumes the rollout once
// (core/learners/ppo_learner.h). The last slot carries over: the next rollout continues from it.
//
// Checkpoints hold the carried slot (hidden states, last actions, the running episodes' return
// and length) and, per environment, the random state its running episode started from with the
// actions taken since. A restore resets each environment from that state and replays the
// actions, so the environments are where they were (they are deterministic, environment.h) and
// the next iteration is bit-identical to the saved run's.
//
// Thread-safety: as Algorithm (one thread at a time).
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/agents/critic_inputs.h"
#include "core/algorithms/algorithm.h"
#include "core/envs/episode_batch.h"
#include "core/learners/ppo_learner.h"
#include "core/rollout/action_selection.h"
#include "core/util/rng.h"
#include "core/util/status_macros.h"

namespace cadp {
namespace {

// Flat vectors in the checkpoint archive, as float32 [n] (integers here are actions and -1,
// exact in float32).
template <typename V>
void PutVector(nn::TensorArchive* a, const std::string& name, const V& v) {
  nn::MatrixF m(1, static_cast<nn::Index>(v.size()));
  for (size_t k = 0; k < v.size(); ++k) m(0, static_cast<nn::Index>(k)) = static_cast<float>(v[k]);
  a->PutMatrix(name, {static_cast<int64_t>(v.size())}, m);
}

template <typename V>
absl::Status GetVector(const nn::TensorArchive& a, const std::string& name, size_t n, V* out) {
  nn::MatrixF m;
  RETURN_IF_ERROR(a.GetMatrix(name, {static_cast<int64_t>(n)}, 1, static_cast<nn::Index>(n), &m));
  out->resize(n);
  for (size_t k = 0; k < n; ++k) {
    (*out)[k] = static_cast<typename V::value_type>(m(0, static_cast<nn::Index>(k)));
  }
  return absl::OkStatus();
}

class OnPolicy final : public Algorithm {
 public:
  OnPolicy(const AlgorithmSetup& setup, std::unique_ptr<PpoLearner> learner)
      : setup_(setup), learner_(std::move(learner)) {
    const Rng root(setup.seed);
    sample_rng_ = root.Fork(1);
    explore_rng_ = root.Fork(2);
  }

  const std::vector<LearnerMetric>& metrics() const override { return learner_->metrics(); }
  std::vector<std::pair<std::string, double>> CollectionFields(int64_t) const override {
    return {};
  }

  absl::Status PrepareTraining() override { return absl::OkStatus(); }
  void ReleaseTraining() override { rollout_ = Rollout(); }

  absl::StatusOr<IterationResult> Iterate(EpisodeRunner& runner,
                                          const IterationContext& context) override;

  std::shared_ptr<const Policy> Snapshot() const override { return learner_->Snapshot(); }
  int64_t train_steps() const override { return learner_->train_steps(); }

  void Save(bool include_data, nn::TensorArchive* a) const override;
  absl::Status Load(const nn::TensorArchive& a, bool load_data) override;

 private:
  // Per training environment: where its running episode stands.
  struct EnvState {
    Rng::State episode_start{};       // the random state its running episode was reset from
    std::vector<int32_t> actions;     // the episode's actions so far, [steps*N]
    double episode_return = 0;
    int length = 0;
  };

  // Resets env e for a new episode (recording the state it starts from).
  void StartEpisode(EpisodeRunner& runner, int e);
  // Brings the environments to the saved episodes (after Load) or starts them (first use).
  absl::Status Begin(EpisodeRunner& runner);
  // Slot t's inputs of env e from the environment, and its avail mask.
  void Observe(EpisodeRunner& runner, int e, int t);

  const AlgorithmSetup setup_;
  std::unique_ptr<PpoLearner> learner_;
  Rng sample_rng_, explore_rng_;
  Rollout rollout_;
  std::vector<EnvState> envs_;
  bool begun_ = false;
  // The carried slot: hidden states [E*N*H] and last actions [E*N] (-1 at an episode start).
  std::vector<float> carry_actor_h_, carry_critic_h_;
  std::vector<int32_t> last_actions_;
  // Scratch: [E*N*O], [E*S], [E*N*A] logits, [E*N*H].
  std::vector<float> obs_, state_, logits_, hidden_;
  nn::MatrixF actor_x_scratch_;
};

void OnPolicy::StartEpisode(EpisodeRunner& runner, int e) {
  Environment& env = runner.env(e);
  EnvState& s = envs_[e];
  s.episode_start = env.random_state();
  env.Reset();
  s.actions.clear();
  s.episode_return = 0;
  s.length = 0;
}

absl::Status OnPolicy::Begin(EpisodeRunner& runner) {
  const int E = runner.size(), N = setup_.spec.n_agents, H = setup_.agent.hidden_dim;
  if (static_cast<int>(envs_.size()) != E) {
    // First use: fresh episodes everywhere.
    envs_.assign(E, EnvState());
    carry_actor_h_.assign(static_cast<size_t>(E) * N * H, 0.0f);
    carry_critic_h_.assign(carry_actor_h_.size(), 0.0f);
    last_actions_.assign(static_cast<size_t>(E) * N, -1);
    for (int e = 0; e < E; ++e) StartEpisode(runner, e);
    return absl::OkStatus();
  }
  // After Load: replay each running episode from its start.
  for (int e = 0; e < E; ++e) {
    Environment& env = runner.env(e);
    EnvState& s = envs_[e];
    env.set_random_state(s.episode_start);
    env.Reset();
    for (size_t k = 0; k < s.actions.size(); k += N) {
      auto step = env.Step(absl::MakeConstSpan(&s.actions[k], N));
      if (!step.ok() || step->terminated) {
        return absl::DataLossError(absl::StrCat(
            "checkpoint: replaying training environment ", e,
            "'s running episode did not reach its saved step (",
            step.ok() ? "it ended early" : step.status().message(), ")"));
      }
    }
  }
  return absl::OkStatus();
}

void OnPolicy::Observe(EpisodeRunner& runner, int e, int t) {
  const EnvironmentSpec& s = setup_.spec;
  const int N = s.n_agents, O = s.obs_size, A = s.n_actions;
  Environment& env = runner.env(e);
  float* obs = &obs_[static_cast<size_t>(e) * N * O];
  float* state = &state_[static_cast<size_t>(e) * s.state_size];
  env.WriteObservations(absl::MakeSpan(obs, static_cast<size_t>(N) * O));
  env.WriteState(absl::MakeSpan(state, s.state_size));
  uint8_t* avail = &rollout_.avail[rollout_.row(t, e, 0) * A];
  env.WriteAvailActions(absl::MakeSpan(avail, static_cast<size_t>(N) * A));
  const PpoConfig& p = setup_.learner.ppo;
  BuildCriticStepInputs(learner_->critic_input(), p.death_mask, N, O, s.state_size, A, obs, state,
                        avail, 1, &rollout_.critic_x[rollout_.row(t, e, 0) * rollout_.critic_inputs]);
}

absl::StatusOr<IterationResult> OnPolicy::Iterate(EpisodeRunner& runner,
                                                  const IterationContext& context) {
  const EnvironmentSpec& s = setup_.spec;
  const int E = runner.size(), N = s.n_agents, O = s.obs_size, A = s.n_actions;
  const int H = setup_.agent.hidden_dim, L = setup_.learner.ppo.rollout_length;
  const Policy& policy = *context.policy;
  if (!begun_) {
    RETURN_IF_ERROR(Begin(runner));
    begun_ = true;
  }
  if (rollout_.steps != L || rollout_.envs != E) {
    rollout_.Resize(E, L, N, A, policy.input_size(), learner_->critic_input_size(), H);
  }
  obs_.resize(static_cast<size_t>(E) * N * O);
  state_.resize(static_cast<size_t>(E) * s.state_size);
  logits_.resize(static_cast<size_t>(E) * N * A);
  hidden_.resize(static_cast<size_t>(E) * N * H);
  std::fill(rollout_.starts.begin(), rollout_.starts.end(), 0);
  std::copy(carry_actor_h_.begin(), carry_actor_h_.end(), rollout_.actor_h.begin());
  std::copy(carry_critic_h_.begin(), carry_critic_h_.end(), rollout_.critic_h.begin());

  IterationResult result;
  const ActionSelector sample = ActionSelector::Sample();
  const size_t slot = static_cast<size_t>(E) * N;
  for (int t = 0; t <= L; ++t) {
    for (int e = 0; e < E; ++e) Observe(runner, e, t);
    BuildStepInputs(policy.input_layout(), obs_.data(), last_actions_.data(), E,
                    &actor_x_scratch_);
    std::copy_n(actor_x_scratch_.data(), slot * policy.input_size(),
                &rollout_.actor_x[t * slot * policy.input_size()]);
    float* critic_h = &rollout_.critic_h[t * slot * H];
    // The critic's value of slot t (slot L: the bootstrap of the last step).
    float* next_critic_h = t < L ? &rollout_.critic_h[(t + 1) * slot * H] : hidden_.data();
    learner_->CriticStep(&rollout_.critic_x[t * slot * rollout_.critic_inputs],
                         static_cast<int>(slot), critic_h, &rollout_.values[t * slot],
                         next_critic_h);
    if (t == L) break;
    const uint8_t* avail = &rollout_.avail[t * slot * A];
    float* actor_h = &rollout_.actor_h[t * slot * H];
    float* next_actor_h = &rollout_.actor_h[(t + 1) * slot * H];
    RETURN_IF_ERROR(policy.Step(context.behaviour, obs_, last_actions_,
                                absl::MakeConstSpan(actor_h, slot * H),
                                absl::MakeSpan(next_actor_h, slot * H), absl::MakeSpan(logits_),
                                {}, absl::MakeConstSpan(avail, slot * A)));
    for (int e = 0; e < E; ++e) {
      for (int i = 0; i < N; ++i) {
        const size_t r = static_cast<size_t>(e) * N + i;
        const float* l = &logits_[r * A];
        const uint8_t* m = &avail[r * A];
        const int32_t a = sample.Select(l, m, A, explore_rng_);
        // log pi(a) over the available actions.
        float max = -std::numeric_limits<float>::infinity();
        for (int j = 0; j < A; ++j) {
          if (m[j] != 0) max = std::max(max, l[j]);
        }
        double total = 0;
        for (int j = 0; j < A; ++j) total += m[j] != 0 ? std::exp(l[j] - max) : 0.0;
        rollout_.actions[t * slot + r] = a;
        rollout_.log_probs[t * slot + r] = static_cast<float>(l[a] - max - std::log(total));
        last_actions_[r] = a;
      }
      Environment& env = runner.env(e);
      EnvState& st = envs_[e];
      const int32_t* acts = &rollout_.actions[t * slot + static_cast<size_t>(e) * N];
      auto step = env.Step(absl::MakeConstSpan(acts, N));
      if (!step.ok()) {
        if (absl::IsUnavailable(step.status())) return step.status();
        return absl::InternalError(
            absl::StrCat("the rollout chose an invalid action: ", step.status().message()));
      }
      st.actions.insert(st.actions.end(), acts, acts + N);
      st.episode_return += step->reward;
      ++st.length;
      rollout_.rewards[static_cast<size_t>(t) * E + e] = step->reward;
      rollout_.next_masks[static_cast<size_t>(t) * E + e] = step->terminated ? 0.0f : 1.0f;
      if (step->terminated) {
        EpisodeSummary summary;
        summary.episode_return = st.episode_return;
        summary.battle_won = step->info.Won(s);
        summary.length = st.length;
        summary.final_info = step->info.values;
        result.episodes.push_back(std::move(summary));
        StartEpisode(runner, e);
        std::fill_n(&next_actor_h[static_cast<size_t>(e) * N * H], N * H, 0.0f);
        std::fill_n(&rollout_.critic_h[((t + 1) * slot + static_cast<size_t>(e) * N) * H], N * H,
                    0.0f);
        std::fill_n(&last_actions_[static_cast<size_t>(e) * N], N, -1);
        if (t + 1 < L) rollout_.starts[static_cast<size_t>(t + 1) * E + e] = 1;
      }
    }
  }
  std::copy_n(&rollout_.actor_h[L * slot * H], slot * H, carry_actor_h_.begin());
  std::copy_n(&rollout_.critic_h[L * slot * H], slot * H, carry_critic_h_.begin());
  const PpoStats stats = learner_->Train(rollout_, context.pruning_weight, sample_rng_);
  result.env_steps = static_cast<int64_t>(E) * L;
  result.learner_steps = stats.minibatches;
  // metric_sums are summed over learner steps: the rollout's means times its minibatch steps.
  for (const auto& [key, value] : stats.metrics) {
    result.metric_sums.push_back(value * stats.minibatches);
  }
  return result;
}

void OnPolicy::Save(bool, nn::TensorArchive* a) const {
  learner_->Save(a);
  a->PutRngState("rng.sample", sample_rng_.state());
  a->PutRngState("rng.explore", explore_rng_.state());
  a->PutInt("onpolicy.envs", static_cast<int64_t>(envs_.size()));
  if (envs_.empty()) return;
  const nn::Index E = static_cast<nn::Index>(envs_.size());
  PutVector(a, "onpolicy.carry.actor_h", carry_actor_h_);
  PutVector(a, "onpolicy.carry.critic_h", carry_critic_h_);
  PutVector(a, "onpolicy.carry.last_actions", last_actions_);
  for (nn::Index e = 0; e < E; ++e) {
    const EnvState& s = envs_[e];
    const std::string key = absl::StrCat("onpolicy.env.", e);
    a->PutRngState(key + ".episode_start", s.episode_start);
    a->PutInt(key + ".length", s.length);
    if (!s.actions.empty()) PutVector(a, key + ".actions", s.actions);
    a->PutDouble(key + ".episode_return", s.episode_return);
  }
}

absl::Status OnPolicy::Load(const nn::TensorArchive& a, bool) {
  RETURN_IF_ERROR(learner_->Load(a));
  ASSIGN_OR_RETURN(auto sample, a.GetRngState("rng.sample"));
  ASSIGN_OR_RETURN(auto explore, a.GetRngState("rng.explore"));
  sample_rng_.set_state(sample);
  explore_rng_.set_state(explore);
  ASSIGN_OR_RETURN(const int64_t E, a.GetInt("onpolicy.envs"));
  envs_.clear();
  begun_ = false;
  if (E == 0) return absl::OkStatus();
  const size_t rows = static_cast<size_t>(E) * setup_.spec.n_agents;
  const size_t hidden = rows * setup_.agent.hidden_dim;
  RETURN_IF_ERROR(GetVector(a, "onpolicy.carry.actor_h", hidden, &carry_actor_h_));
  RETURN_IF_ERROR(GetVector(a, "onpolicy.carry.critic_h", hidden, &carry_critic_h_));
  RETURN_IF_ERROR(GetVector(a, "onpolicy.carry.last_actions", rows, &last_actions_));
  envs_.resize(E);
  for (int64_t e = 0; e < E; ++e) {
    EnvState& s = envs_[e];
    const std::string key = absl::StrCat("onpolicy.env.", e);
    ASSIGN_OR_RETURN(s.episode_start, a.GetRngState(key + ".episode_start"));
    ASSIGN_OR_RETURN(s.episode_return, a.GetDouble(key + ".episode_return"));
    ASSIGN_OR_RETURN(const int64_t length, a.GetInt(key + ".length"));
    if (length < 0 || length > setup_.spec.episode_limit) {
      return absl::InvalidArgumentError(
          absl::StrCat("checkpoint: ", key, ".length ", length, " is outside the episode limit"));
    }
    s.length = static_cast<int>(length);
    s.actions.clear();
    if (length > 0) {
      RETURN_IF_ERROR(GetVector(a, key + ".actions",
                                static_cast<size_t>(length) * setup_.spec.n_agents, &s.actions));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Algorithm>> CreateOnPolicy(const AlgorithmSetup& setup) {
  ASSIGN_OR_RETURN(auto learner, PpoLearner::Create(setup.agent, setup.learner, setup.pruning,
                                                    setup.spec, setup.seed));
  return std::unique_ptr<Algorithm>(new OnPolicy(setup, std::move(learner)));
}

AlgorithmMemory EstimateOnPolicyMemory(const AlgorithmSetup& s) {
  const EnvironmentSpec& spec = s.spec;
  const AgentInputLayout layout =
      MakeAgentInputLayout(s.agent, spec.n_agents, spec.n_actions, spec.obs_size);
  const int critic_in = CriticInputSize(
      s.learner.ppo.agent_specific_state ? CriticInput::kAgentSpecific : CriticInput::kStateId,
      spec.n_agents, spec.obs_size, spec.state_size);
  const int H = s.agent.hidden_dim;
  AlgorithmMemory m;
  m.data_bytes = Rollout::Bytes(s.parallel_envs, s.learner.ppo.rollout_length, spec.n_agents,
                                spec.n_actions, layout.input_size, critic_in, H);
  // A minibatch's tape: about 20 hidden-sized activations per agent row for the actor and the
  // critic together, plus the inputs, over the rollout's rows divided among the minibatches.
  const double rows = static_cast<double>(s.parallel_envs) * s.learner.ppo.rollout_length *
                      spec.n_agents / s.learner.ppo.num_mini_batch;
  m.batch_bytes = static_cast<int64_t>(rows * (20.0 * H + layout.input_size + critic_in) * 8);
  // Weights, gradients, two Adam moments and the acting snapshot: five copies of each network.
  const double actor = layout.input_size * (H + 2.0) + 9.0 * H * H + H * spec.n_actions;
  const double critic = critic_in * (H + 2.0) + 9.0 * H * H;
  m.parameter_bytes = static_cast<int64_t>(5 * (actor + critic) * sizeof(float));
  return m;
}

}  // namespace

CADP_REGISTER_ALGORITHM(
    mappo, AlgorithmType{.name = "mappo",
                         .description = "MAPPO (marlbenchmark/on-policy's rMAPPO, or MAPPO without "
                                        "the GRU) from on-policy rollouts, with the CADP-PG actor "
                                        "and its pruning loss for CADP agents",
                         .architectures = {AgentArchitecture::kMappo},
                         .create = CreateOnPolicy,
                         .estimate_memory = EstimateOnPolicyMemory})

}  // namespace cadp
