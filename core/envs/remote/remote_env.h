// Client-hosted environments: scenarios named `remote/<name>` whose environments run in a client
// process (design section 2; docs/hosted.md).
//
// A host registers with AttachHost(): a scenario name, the full EnvironmentSpec (as the native
// families', SMAC's get_env_info and unit_dim included), a number of slots and a transport
// (host_transport.h). While its HostAttachment lives, the scenario is in the registry:
// ListScenarios shows it with its spec, and MakeEnvironment("remote/<name>") returns an Environment
// that takes one free slot (RESOURCE_EXHAUSTED when all are taken) and gives it back when
// destroyed. So a training run, PolicyService.Act and evaluation use it like a native scenario.
//
// Every reply is checked; a lost host, a missed deadline or a malformed reply (wrong sizes, a
// non-finite number, a mask value other than 0/1, an agent with no available action, a reply to
// another command) is a fault: the environment's health() and Step() report an
// EnvironmentFault naming the scenario and the slot, the episode is over, and the next Reset()
// tries again. When the attachment is destroyed the scenario leaves the registry, but environments
// already made keep their slots: a host that attaches again with the same name and the same spec
// serves them again (a different spec is INVALID_ARGUMENT while any of them lives). Listeners
// (AddHostAttachListener) hear of each attachment, so that paused runs can resume.
//
// Seeds: a reset carries a seed when the environment was just created (its construction seed) or
// when Reset(seed) was called, and none otherwise, exactly the native environments' rule, so a
// host that forwards a native environment replays its episodes. A host that seeds only at
// construction (SMAC) registers with seeded_resets = false and ignores them.
//
// Environments made here support no frames (CurrentFrame is nullopt) and their random_state is
// not the host's: a checkpoint cannot replay a hosted environment's episodes.
//
// Thread-safety: all functions are safe for concurrent use; each Environment needs external
// synchronization as any other.
//
// Example:
//   HostRegistration reg;
//   reg.name = "remote/coin";
//   reg.spec = ...;  // n_agents, n_actions, obs_size, ...
//   reg.slots = 4;
//   ASSIGN_OR_RETURN(std::unique_ptr<HostAttachment> attached, AttachHost(reg, transport));
//   ASSIGN_OR_RETURN(auto env, MakeEnvironment("remote/coin", {}, /*seed=*/1));
#ifndef CADP_CORE_ENVS_REMOTE_REMOTE_ENV_H_
#define CADP_CORE_ENVS_REMOTE_REMOTE_ENV_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "core/envs/remote/host_transport.h"
#include "core/envs/spec.h"

namespace cadp {

// The prefix every hosted scenario's name starts with.
inline constexpr char kRemotePrefix[] = "remote/";
// Limits on a registration (INVALID_ARGUMENT beyond them).
inline constexpr int kMaxHostSlots = 256;
inline constexpr int64_t kMaxHostValuesPerStep = int64_t{1} << 22;  // obs + state + mask values

// What a host declares when it registers.
struct HostRegistration {
  std::string name;  // "remote/<name>": letters, digits and _ . - /
  std::string description;
  // Empty name lists are filled with obs_0.., state_0.., action_0..; nonempty ones must have
  // exactly obs_size, state_size, n_actions entries.
  EnvironmentSpec spec;
  int slots = 1;
  bool seeded_resets = true;                           // the host honours per-episode seeds
  absl::Duration command_timeout = absl::Seconds(30);  // per command, (0, 1 hour]
};

// Checks a registration and fills the spec's default names. INVALID_ARGUMENT naming the field.
absl::StatusOr<HostRegistration> ValidateHostRegistration(HostRegistration registration);

// The empty string when `a` and `b` are the same spec, else the first field that differs, as
// "n_agents 3 != 5".
std::string SpecDifference(const EnvironmentSpec& a, const EnvironmentSpec& b);

// A host's hold on its scenario; destroying it detaches the host (see the header comment).
class HostAttachment {
 public:
  virtual ~HostAttachment() = default;
  HostAttachment(const HostAttachment&) = delete;
  HostAttachment& operator=(const HostAttachment&) = delete;
  virtual const HostRegistration& registration() const = 0;

 protected:
  HostAttachment() = default;
};

// Attaches `transport` as the host of `registration.name`. Errors: INVALID_ARGUMENT for a bad
// registration, or for a spec other than the one that environments of this scenario still use;
// ALREADY_EXISTS while another host serves the name.
absl::StatusOr<std::unique_ptr<HostAttachment>> AttachHost(
    HostRegistration registration, std::shared_ptr<HostTransport> transport);

// `listener(name)` is called, outside any lock, after each successful AttachHost. Returns an id
// for RemoveHostAttachListener.
int AddHostAttachListener(std::function<void(const std::string& name)> listener);
void RemoveHostAttachListener(int id);

}  // namespace cadp

#endif  // CADP_CORE_ENVS_REMOTE_REMOTE_ENV_H_
