#include "core/envs/environment.h"

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/logging.h"

namespace cadp {
namespace {
constexpr absl::string_view kFaultPayload = "type.cadp.dev/environment_fault";
}  // namespace

absl::Status EnvironmentFault(absl::string_view message) {
  absl::Status status = absl::UnavailableError(message);
  status.SetPayload(kFaultPayload, absl::Cord("1"));
  return status;
}

bool IsEnvironmentFault(const absl::Status& status) {
  return absl::IsUnavailable(status) && status.GetPayload(kFaultPayload).has_value();
}

void Environment::Reset(std::optional<uint64_t> seed) {
  if (seed.has_value()) rng_.Seed(*seed);
  reset_seed_ = seed;
  episode_step_ = 0;
  needs_reset_ = false;
  DoReset();
}

absl::Status Environment::CheckActions(absl::Span<const int32_t> actions) const {
  const EnvironmentSpec& s = spec();
  if (absl::Status h = health(); !h.ok()) return h;
  if (needs_reset_) {
    return absl::FailedPreconditionError(
        episode_step_ == 0 ? "environment was never reset; call Reset first"
                           : "the episode has ended; call Reset before stepping again");
  }
  if (static_cast<int>(actions.size()) != s.n_agents) {
    return absl::InvalidArgumentError(
        absl::StrCat("expected ", s.n_agents, " actions (one per agent), got ", actions.size()));
  }
  for (int agent = 0; agent < s.n_agents; ++agent) {
    const int action = actions[agent];
    if (action < 0 || action >= s.n_actions) {
      return absl::InvalidArgumentError(absl::StrCat("agent ", agent, ": action ", action,
                                                     " is out of range [0, ", s.n_actions, ")"));
    }
    if (!IsActionAvailable(agent, action)) {
      std::vector<uint8_t> mask = AvailActions();
      std::vector<int> row(mask.begin() + agent * s.n_actions,
                           mask.begin() + (agent + 1) * s.n_actions);
      return absl::InvalidArgumentError(absl::StrCat(
          "agent ", agent, ": action ", action, " (", s.action_names[action],
          ") is not available; avail_actions[", agent, "] = [", absl::StrJoin(row, ","), "]"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<StepResult> Environment::Step(absl::Span<const int32_t> actions) {
  if (absl::Status st = CheckActions(actions); !st.ok()) return st;
  StepResult result = DoStep(actions);
  if (absl::Status h = health(); !h.ok()) {
    needs_reset_ = true;
    return h;
  }
  CADP_CHECK(result.info.values.size() == spec().step_info_keys.size())
      << "a step must report one info value per spec().step_info_keys";
  ++episode_step_;
  result.info.episode_step = episode_step_;
  if (!result.terminated && episode_step_ >= spec().episode_limit) {
    // SMAC's time limit (starcraft2.py step): the episode ends, terminated, and info's
    // episode_limit is set only with continuing_episode. A PyMARL runner stores
    // terminated != episode_limit, so it bootstraps through the limit only then.
    result.truncated = true;
    result.terminated = true;
    result.info.episode_limit = continuing_episode_;
  }
  if (result.terminated || result.truncated) needs_reset_ = true;
  return result;
}

double StepInfo::Value(const EnvironmentSpec& spec, absl::string_view key, double fallback) const {
  for (size_t k = 0; k < spec.step_info_keys.size() && k < values.size(); ++k) {
    if (spec.step_info_keys[k] == key) return values[k];
  }
  return fallback;
}

std::vector<float> Environment::Observations() const {
  std::vector<float> out(static_cast<size_t>(spec().n_agents) * spec().obs_size);
  WriteObservations(absl::MakeSpan(out));
  return out;
}

std::vector<float> Environment::State() const {
  std::vector<float> out(spec().state_size);
  WriteState(absl::MakeSpan(out));
  return out;
}

std::vector<uint8_t> Environment::AvailActions() const {
  std::vector<uint8_t> out(static_cast<size_t>(spec().n_agents) * spec().n_actions);
  WriteAvailActions(absl::MakeSpan(out));
  return out;
}

}  // namespace cadp
