// HostTransport: how a client-hosted environment's commands reach the client that runs it.
//
// A host (a client process: Python around smac's StarCraft2Env, a PettingZoo game, a robot)
// serves `slots` environments of one scenario. The server drives each slot with commands, a reset
// (with an optional seed) or a step (one action per agent), and the host answers each with the
// slot's new observations, state, avail_actions and, for a step, reward, terminated and the step
// info. The transport only carries them: RemoteEnvironment (remote_env.h) checks every reply
// (command id, sizes, finite numbers, a usable mask), so a transport need not trust the host.
//
// The gRPC implementation (one bidirectional stream per host) lives in server/; tests use an
// in-process fake. Nothing here depends on gRPC.
//
// Thread-safety: implementations must be safe for concurrent Call()s on different slots; calls on
// one slot are serialized by its environment.
#ifndef CADP_CORE_ENVS_REMOTE_HOST_TRANSPORT_H_
#define CADP_CORE_ENVS_REMOTE_HOST_TRANSPORT_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/time.h"

namespace cadp {

// One command for one slot of a host.
struct HostCommand {
  enum class Kind { kReset, kStep };
  // Unique within the process and increasing; the reply must carry it back.
  uint64_t id = 0;
  int slot = 0;
  Kind kind = Kind::kReset;
  // kReset: restart the slot's random stream here (absent: continue it). A host whose environment
  // seeds only at construction (SMAC) ignores it and says so in its registration.
  std::optional<uint64_t> seed;
  std::vector<int32_t> actions;  // kStep: n_agents actions
};

// A host's answer to one command, as received (unchecked).
struct HostReply {
  uint64_t command_id = 0;
  std::vector<float> observations;     // [n_agents x obs_size]
  std::vector<float> state;            // [state_size]
  std::vector<uint8_t> avail_actions;  // [n_agents x n_actions], 0/1
  // A step's results (zero for a reset).
  float reward = 0;
  bool terminated = false;
  bool episode_limit = false;       // SMAC's info["episode_limit"]
  std::vector<double> info_values;  // one per spec.step_info_keys, in that order
};

class HostTransport {
 public:
  virtual ~HostTransport() = default;

  // Sends `command` to its slot and waits for the reply, at most `deadline`.
  // Errors: UNAVAILABLE - the host is gone (disconnected, or never had this slot);
  //         DEADLINE_EXCEEDED - no reply in time (a later reply to this command is discarded).
  // Any reply the host sends is returned as is; checking it is the caller's job.
  virtual absl::Status Call(const HostCommand& command, absl::Duration deadline,
                            HostReply* reply) = 0;
};

}  // namespace cadp

#endif  // CADP_CORE_ENVS_REMOTE_HOST_TRANSPORT_H_
