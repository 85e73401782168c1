#include "core/envs/remote/remote_env.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "core/envs/environment.h"
#include "core/envs/registry.h"
#include "core/util/logging.h"

namespace cadp {
namespace {

// One hosted scenario: shared by its registry factory, its attachment and its environments, so
// that environments outlive a host and meet the next one.
struct Hosted {
  std::string name;
  EnvironmentSpec spec;  // the same for every host that attaches (checked)

  absl::Mutex mu;
  HostRegistration registration ABSL_GUARDED_BY(mu);             // the current or last host's
  std::shared_ptr<HostTransport> transport ABSL_GUARDED_BY(mu);  // null while detached
  std::vector<bool> leased ABSL_GUARDED_BY(mu);                  // one per slot ever served
  int live_environments ABSL_GUARDED_BY(mu) = 0;
};

struct HostTable {
  absl::Mutex mu;
  std::map<std::string, std::shared_ptr<Hosted>, std::less<>> scenarios ABSL_GUARDED_BY(mu);
  std::map<int, std::function<void(const std::string&)>> listeners ABSL_GUARDED_BY(mu);
  int next_listener ABSL_GUARDED_BY(mu) = 0;
};

HostTable& Table() {
  static HostTable* table = new HostTable();
  return *table;
}

// Drops `hosted` from the table once no host serves it and no environment holds a slot.
void ForgetIfUnused(const std::shared_ptr<Hosted>& hosted) {
  HostTable& t = Table();
  absl::MutexLock table_lock(&t.mu);
  absl::MutexLock lock(&hosted->mu);
  if (hosted->transport != nullptr || hosted->live_environments > 0) return;
  auto it = t.scenarios.find(hosted->name);
  if (it != t.scenarios.end() && it->second == hosted) t.scenarios.erase(it);
}

bool AllFinite(absl::Span<const float> v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

class RemoteEnvironment final : public Environment {
 public:
  RemoteEnvironment(std::shared_ptr<Hosted> hosted, int slot, uint64_t seed)
      : Environment(seed),
        hosted_(std::move(hosted)),
        spec_(hosted_->spec),
        slot_(slot),
        construction_seed_(seed) {
    const size_t n = spec_.n_agents;
    obs_.assign(n * spec_.obs_size, 0.0f);
    state_.assign(spec_.state_size, 0.0f);
    avail_.assign(n * spec_.n_actions, 0);
    for (size_t i = 0; i < n; ++i) avail_[i * spec_.n_actions] = 1;
  }

  ~RemoteEnvironment() override {
    {
      absl::MutexLock lock(&hosted_->mu);
      hosted_->leased[slot_] = false;
      --hosted_->live_environments;
    }
    ForgetIfUnused(hosted_);
  }

  const EnvironmentSpec& spec() const override { return spec_; }
  absl::Status health() const override { return fault_; }

  void WriteObservations(absl::Span<float> out) const override {
    CADP_CHECK(out.size() == obs_.size());
    std::copy(obs_.begin(), obs_.end(), out.begin());
  }
  void WriteState(absl::Span<float> out) const override {
    CADP_CHECK(out.size() == state_.size());
    std::copy(state_.begin(), state_.end(), out.begin());
  }
  void WriteAvailActions(absl::Span<uint8_t> out) const override {
    CADP_CHECK(out.size() == avail_.size());
    std::copy(avail_.begin(), avail_.end(), out.begin());
  }

 protected:
  void DoReset() override {
    HostCommand command;
    command.kind = HostCommand::Kind::kReset;
    if (reset_seed().has_value()) {
      command.seed = reset_seed();
    } else if (!reset_once_) {
      command.seed = construction_seed_;
    }
    if (Exchange(command).ok()) reset_once_ = true;
  }

  StepResult DoStep(absl::Span<const int32_t> actions) override {
    HostCommand command;
    command.kind = HostCommand::Kind::kStep;
    command.actions.assign(actions.begin(), actions.end());
    StepResult result;
    result.info.values.assign(spec_.step_info_keys.size(), 0.0);
    if (!Exchange(command).ok()) {
      result.terminated = true;
      return result;
    }
    result.reward = reply_.reward;
    result.terminated = reply_.terminated;
    result.info.episode_limit = reply_.episode_limit;
    std::copy(reply_.info_values.begin(), reply_.info_values.end(), result.info.values.begin());
    return result;
  }

  bool IsActionAvailable(int agent, int action) const override {
    return avail_[static_cast<size_t>(agent) * spec_.n_actions + action] != 0;
  }

 private:
  // Sends `command`, checks the reply and takes it as the current step; on any failure records
  // and returns the fault, leaving a harmless current step (zeros, only no-op available).
  absl::Status Exchange(HostCommand& command) {
    // Unique across environments, so that a transport can tell a late reply to a slot's previous
    // command (a lower id) from a reply to another command.
    static std::atomic<uint64_t> last_id{0};
    command.id = ++last_id;
    command.slot = slot_;
    std::shared_ptr<HostTransport> transport;
    absl::Duration deadline;
    {
      absl::MutexLock lock(&hosted_->mu);
      transport = hosted_->transport;
      deadline = hosted_->registration.command_timeout;
    }
    const std::string what =
        absl::StrCat(command.kind == HostCommand::Kind::kReset ? "reset" : "step", " (command ",
                     command.id, ")");
    absl::Status st;
    if (transport == nullptr) {
      st = absl::UnavailableError("no host is connected");
    } else {
      st = transport->Call(command, deadline, &reply_);
      if (absl::IsDeadlineExceeded(st)) {
        st = absl::DeadlineExceededError(
            absl::StrCat("the host did not answer within the command timeout of ",
                         absl::FormatDuration(deadline)));
      }
      if (st.ok()) st = CheckReply(command);
    }
    if (!st.ok()) {
      fault_ = EnvironmentFault(
          absl::StrCat(hosted_->name, " slot ", slot_, ": ", what, " failed: ", st.message(),
                       "; the episode is dropped, and a host that registers ", hosted_->name,
                       " again with the same spec serves this slot again"));
      std::fill(obs_.begin(), obs_.end(), 0.0f);
      std::fill(state_.begin(), state_.end(), 0.0f);
      std::fill(avail_.begin(), avail_.end(), 0);
      for (int i = 0; i < spec_.n_agents; ++i) avail_[i * spec_.n_actions] = 1;
      return fault_;
    }
    fault_ = absl::OkStatus();
    obs_.swap(reply_.observations);
    state_.swap(reply_.state);
    avail_.swap(reply_.avail_actions);
    return absl::OkStatus();
  }

  absl::Status CheckReply(const HostCommand& command) const {
    const HostReply& r = reply_;
    if (r.command_id != command.id) {
      return absl::InvalidArgumentError(
          absl::StrCat("the reply is to command ", r.command_id, ", not to command ", command.id));
    }
    const size_t n = spec_.n_agents, a = spec_.n_actions;
    auto size_error = [&](absl::string_view field, size_t got, size_t want) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, " has ", got, " values, expected ", want));
    };
    if (r.observations.size() != n * spec_.obs_size) {
      return size_error("observations", r.observations.size(), n * spec_.obs_size);
    }
    if (r.state.size() != static_cast<size_t>(spec_.state_size)) {
      return size_error("state", r.state.size(), spec_.state_size);
    }
    if (r.avail_actions.size() != n * a) {
      return size_error("avail_actions", r.avail_actions.size(), n * a);
    }
    if (command.kind == HostCommand::Kind::kStep &&
        r.info_values.size() != spec_.step_info_keys.size()) {
      return size_error("the step info", r.info_values.size(), spec_.step_info_keys.size());
    }
    if (!AllFinite(r.observations)) return absl::InvalidArgumentError("observations not finite");
    if (!AllFinite(r.state)) return absl::InvalidArgumentError("state not finite");
    if (!std::isfinite(r.reward)) return absl::InvalidArgumentError("reward not finite");
    for (double v : r.info_values) {
      if (!std::isfinite(v)) return absl::InvalidArgumentError("a step info value not finite");
    }
    for (size_t i = 0; i < n; ++i) {
      bool any = false;
      for (size_t j = 0; j < a; ++j) {
        const uint8_t m = r.avail_actions[i * a + j];
        if (m > 1) {
          return absl::InvalidArgumentError(
              absl::StrCat("avail_actions[", i, "][", j, "] = ", int{m}, ", not 0 or 1"));
        }
        any = any || m == 1;
      }
      if (!any) {
        return absl::InvalidArgumentError(absl::StrCat(
            "agent ", i, " has no available action (SMAC gives a dead agent its no-op)"));
      }
    }
    return absl::OkStatus();
  }

  std::shared_ptr<Hosted> hosted_;
  const EnvironmentSpec spec_;
  const int slot_;
  const uint64_t construction_seed_;
  bool reset_once_ = false;
  absl::Status fault_ =
      absl::FailedPreconditionError("environment was never reset; call Reset first");
  HostReply reply_;
  std::vector<float> obs_, state_;
  std::vector<uint8_t> avail_;
};

absl::StatusOr<std::unique_ptr<Environment>> MakeRemote(const std::shared_ptr<Hosted>& hosted,
                                                        uint64_t seed) {
  int slot = -1;
  {
    absl::MutexLock lock(&hosted->mu);
    const int served = hosted->transport == nullptr ? 0 : hosted->registration.slots;
    for (int i = 0; i < served; ++i) {
      if (!hosted->leased[i]) {
        slot = i;
        break;
      }
    }
    if (slot < 0) {
      return absl::ResourceExhaustedError(absl::StrCat(
          hosted->name, ": all ", served,
          " slots of its host are in use (a training run takes "
          "runner.parallel_envs of them plus as many test slots, up to evaluation.test_episodes); "
          "close environments or register the host with more slots"));
    }
    hosted->leased[slot] = true;
    ++hosted->live_environments;
  }
  return std::unique_ptr<Environment>(new RemoteEnvironment(hosted, slot, seed));
}

class Attachment final : public HostAttachment {
 public:
  Attachment(std::shared_ptr<Hosted> hosted, HostRegistration registration,
             std::shared_ptr<HostTransport> transport)
      : hosted_(std::move(hosted)),
        registration_(std::move(registration)),
        transport_(std::move(transport)) {}

  ~Attachment() override {
    {
      HostTable& t = Table();
      absl::MutexLock table_lock(&t.mu);
      absl::MutexLock lock(&hosted_->mu);
      if (hosted_->transport == transport_) {
        hosted_->transport = nullptr;
        UnregisterEnvironment(hosted_->name);
      }
    }
    ForgetIfUnused(hosted_);
  }

  const HostRegistration& registration() const override { return registration_; }

 private:
  std::shared_ptr<Hosted> hosted_;
  HostRegistration registration_;
  std::shared_ptr<HostTransport> transport_;
};

bool ValidNameChar(char c) {
  return absl::ascii_isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-' ||
         c == '/';
}

absl::Status CheckNames(std::vector<std::string>& names, int size, absl::string_view field,
                        absl::string_view stem) {
  if (names.empty()) {
    for (int i = 0; i < size; ++i) names.push_back(absl::StrCat(stem, i));
    return absl::OkStatus();
  }
  if (static_cast<int>(names.size()) != size) {
    return absl::InvalidArgumentError(
        absl::StrCat("spec.", field, " has ", names.size(), " entries, expected ", size));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<HostRegistration> ValidateHostRegistration(HostRegistration r) {
  const absl::string_view tail = absl::StripPrefix(r.name, kRemotePrefix);
  if (!absl::StartsWith(r.name, kRemotePrefix) || tail.empty() || r.name.size() > 128 ||
      !std::all_of(tail.begin(), tail.end(), ValidNameChar)) {
    return absl::InvalidArgumentError(absl::StrCat("a hosted scenario's name is ", kRemotePrefix,
                                                   "<name> (letters, digits, _ . - /, at most "
                                                   "128 characters); got '",
                                                   r.name, "'"));
  }
  EnvironmentSpec& s = r.spec;
  auto positive = [](absl::string_view field, int v) -> absl::Status {
    if (v >= 1) return absl::OkStatus();
    return absl::InvalidArgumentError(absl::StrCat("spec.", field, " must be at least 1, got ", v));
  };
  if (absl::Status st = positive("n_agents", s.n_agents); !st.ok()) return st;
  if (absl::Status st = positive("n_actions", s.n_actions); !st.ok()) return st;
  if (absl::Status st = positive("obs_size", s.obs_size); !st.ok()) return st;
  if (absl::Status st = positive("state_size", s.state_size); !st.ok()) return st;
  if (absl::Status st = positive("episode_limit", s.episode_limit); !st.ok()) return st;
  const int64_t per_step =
      int64_t{s.n_agents} * s.obs_size + s.state_size + int64_t{s.n_agents} * s.n_actions;
  if (per_step > kMaxHostValuesPerStep || s.episode_limit > 100000) {
    return absl::InvalidArgumentError(absl::StrCat(
        "spec too large: ", per_step, " values per step (at most ", kMaxHostValuesPerStep,
        ") and episode_limit ", s.episode_limit, " (at most 100000)"));
  }
  if (s.unit_dim < 0 || int64_t{s.unit_dim} * s.n_agents > s.state_size) {
    return absl::InvalidArgumentError(absl::StrCat("spec.unit_dim ", s.unit_dim, " x n_agents ",
                                                   s.n_agents, " exceeds state_size ",
                                                   s.state_size));
  }
  if (absl::Status st = CheckNames(s.obs_feature_names, s.obs_size, "obs_feature_names", "obs_");
      !st.ok()) {
    return st;
  }
  if (absl::Status st =
          CheckNames(s.state_feature_names, s.state_size, "state_feature_names", "state_");
      !st.ok()) {
    return st;
  }
  if (absl::Status st = CheckNames(s.action_names, s.n_actions, "action_names", "action_");
      !st.ok()) {
    return st;
  }
  if (!s.win_key.empty() && std::find(s.step_info_keys.begin(), s.step_info_keys.end(),
                                      s.win_key) == s.step_info_keys.end()) {
    return absl::InvalidArgumentError(absl::StrCat("spec.win_key '", s.win_key,
                                                   "' is not one of spec.step_info_keys [",
                                                   absl::StrJoin(s.step_info_keys, ", "), "]"));
  }
  if (r.slots < 1 || r.slots > kMaxHostSlots) {
    return absl::InvalidArgumentError(
        absl::StrCat("slots must be in [1, ", kMaxHostSlots, "], got ", r.slots));
  }
  if (r.command_timeout <= absl::ZeroDuration() || r.command_timeout > absl::Hours(1)) {
    return absl::InvalidArgumentError(absl::StrCat("the command timeout must be in (0, 1h], got ",
                                                   absl::FormatDuration(r.command_timeout)));
  }
  return r;
}

std::string SpecDifference(const EnvironmentSpec& a, const EnvironmentSpec& b) {
  auto num = [](absl::string_view f, int x, int y) {
    return x == y ? std::string() : absl::StrCat(f, " ", x, " != ", y);
  };
  auto list = [](absl::string_view f, const std::vector<std::string>& x,
                 const std::vector<std::string>& y) {
    return x == y
               ? std::string()
               : absl::StrCat(f, " [", absl::StrJoin(x, ","), "] != [", absl::StrJoin(y, ","), "]");
  };
  for (std::string d :
       {num("n_agents", a.n_agents, b.n_agents), num("n_actions", a.n_actions, b.n_actions),
        num("obs_size", a.obs_size, b.obs_size), num("state_size", a.state_size, b.state_size),
        num("episode_limit", a.episode_limit, b.episode_limit),
        num("unit_dim", a.unit_dim, b.unit_dim),
        list("step_info_keys", a.step_info_keys, b.step_info_keys),
        a.win_key == b.win_key ? std::string()
                               : absl::StrCat("win_key '", a.win_key, "' != '", b.win_key, "'"),
        list("obs_feature_names", a.obs_feature_names, b.obs_feature_names),
        list("state_feature_names", a.state_feature_names, b.state_feature_names),
        list("action_names", a.action_names, b.action_names)}) {
    if (!d.empty()) return d;
  }
  return "";
}

absl::StatusOr<std::unique_ptr<HostAttachment>> AttachHost(
    HostRegistration registration, std::shared_ptr<HostTransport> transport) {
  CADP_CHECK(transport != nullptr);
  auto validated = ValidateHostRegistration(std::move(registration));
  if (!validated.ok()) return validated.status();
  HostRegistration& reg = *validated;
  std::shared_ptr<Hosted> hosted;
  {
    HostTable& t = Table();
    absl::MutexLock table_lock(&t.mu);
    auto it = t.scenarios.find(reg.name);
    if (it == t.scenarios.end()) {
      hosted = std::make_shared<Hosted>();
      hosted->name = reg.name;
      hosted->spec = reg.spec;
      t.scenarios.emplace(reg.name, hosted);
    } else {
      hosted = it->second;
    }
    absl::MutexLock lock(&hosted->mu);
    if (std::string d = SpecDifference(hosted->spec, reg.spec); !d.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          reg.name, " is registered with another spec (", d, ", registered != yours), ",
          hosted->transport != nullptr ? "by a host that is connected"
                                       : absl::StrCat("and ", hosted->live_environments,
                                                      " environment(s) of it wait for a host "
                                                      "with that spec"),
          "; register under another name, or close what uses it first"));
    }
    if (hosted->transport != nullptr) {
      return absl::AlreadyExistsError(
          absl::StrCat(reg.name,
                       " is already hosted by another client; close that host first or pick "
                       "another name"));
    }
    ScenarioInfo info;
    info.name = reg.name;
    info.description = reg.description.empty()
                           ? absl::StrCat("hosted by a client (", reg.slots, " slots)")
                           : reg.description;
    info.spec = reg.spec;
    std::weak_ptr<Hosted> weak = hosted;
    absl::Status registered = TryRegisterEnvironment(
        std::move(info),
        [weak](const EnvironmentOptions&,
               uint64_t seed) -> absl::StatusOr<std::unique_ptr<Environment>> {
          std::shared_ptr<Hosted> h = weak.lock();
          if (h == nullptr) return absl::UnavailableError("the scenario's host has gone");
          return MakeRemote(h, seed);
        });
    if (!registered.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(reg.name, " names a built-in scenario"));
    }
    hosted->registration = reg;
    hosted->transport = transport;
    if (hosted->leased.size() < static_cast<size_t>(reg.slots)) hosted->leased.resize(reg.slots);
  }
  std::vector<std::function<void(const std::string&)>> listeners;
  {
    HostTable& t = Table();
    absl::MutexLock lock(&t.mu);
    for (const auto& [id, f] : t.listeners) listeners.push_back(f);
  }
  for (const auto& f : listeners) f(reg.name);
  return std::unique_ptr<HostAttachment>(new Attachment(hosted, reg, std::move(transport)));
}

int AddHostAttachListener(std::function<void(const std::string& name)> listener) {
  HostTable& t = Table();
  absl::MutexLock lock(&t.mu);
  const int id = t.next_listener++;
  t.listeners.emplace(id, std::move(listener));
  return id;
}

void RemoveHostAttachListener(int id) {
  HostTable& t = Table();
  absl::MutexLock lock(&t.mu);
  t.listeners.erase(id);
}

}  // namespace cadp
