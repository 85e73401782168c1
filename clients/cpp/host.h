// cadp::Host: serve your own environments to a cadp-server as scenario `remote/<name>`, over
// EnvironmentService.HostEnvironments (docs/hosted.md), from C++.
//
// A HostedEnvironment is SMAC's StarCraft2Env interface in C++: Reset, Step -> (reward,
// terminated, info values), and the current observations, state and avail_actions. Host()
// registers the scenario with `options.spec` and `options.slots`, makes one environment per slot
// with `factory`, and serves the server's commands on a thread of its own (in arrival order)
// until Close(), the end of the stream, or a HostedEnvironment that throws.
//
// Thread-safety: commands() is safe from any thread; Close() and Wait() from one thread at a time
// (the owner's). The environments are called from the host's thread only.
//
// Example:
//   cadp::HostOptions options;
//   options.name = "remote/penalty";
//   options.spec = ...;  // n_agents, n_actions, obs_size, state_size, episode_limit, ...
//   options.slots = 2;
//   ASSIGN_OR_RETURN(auto host, cadp::Host(client, options, [] { return MakeMyEnv(); }));
//   host->Wait();  // until the stream ends
#ifndef CADP_CLIENTS_CPP_HOST_H_
#define CADP_CLIENTS_CPP_HOST_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "cadp/v1/environment.grpc.pb.h"
#include "clients/cpp/client.h"

namespace cadp {

// One step's results, SMAC's (reward, terminated, info).
struct HostedStep {
  float reward = 0;
  bool terminated = false;
  bool episode_limit = false;       // SMAC's info["episode_limit"]
  std::vector<double> info_values;  // one per spec.step_info_keys
};

class HostedEnvironment {
 public:
  virtual ~HostedEnvironment() = default;
  // A new episode; `seed` when the server sends one and the host registered seeded_resets.
  virtual void Reset(std::optional<uint64_t> seed) = 0;
  virtual HostedStep Step(const std::vector<int32_t>& actions) = 0;
  virtual std::vector<float> Observations() const = 0;    // [n_agents * obs_size]
  virtual std::vector<float> State() const = 0;           // [state_size]
  virtual std::vector<uint8_t> AvailActions() const = 0;  // [n_agents * n_actions], 0/1
};

struct HostOptions {
  std::string name;  // "remote/<name>"
  std::string description;
  v1::EnvironmentSpec spec;
  int slots = 1;
  bool seeded_resets = false;
  absl::Duration command_timeout = absl::Seconds(30);
};

class EnvironmentHost {
 public:
  ~EnvironmentHost();  // Close()
  EnvironmentHost(const EnvironmentHost&) = delete;
  EnvironmentHost& operator=(const EnvironmentHost&) = delete;

  // The spec as the server holds it (default names filled in).
  const v1::EnvironmentSpec& spec() const { return spec_; }
  // Ends the stream (half-closes it and waits for the server's end) and joins the thread.
  void Close();
  // Blocks until the stream ends; its final status (OK after Close or a server that ended it
  // cleanly).
  absl::Status Wait();
  int64_t commands() const;

 private:
  friend absl::StatusOr<std::unique_ptr<EnvironmentHost>> Host(
      Client& client, const HostOptions& options,
      const std::function<std::unique_ptr<HostedEnvironment>()>& factory);
  EnvironmentHost() = default;
  void Serve();

  std::unique_ptr<grpc::ClientContext> context_;
  std::unique_ptr<
      grpc::ClientReaderWriter<v1::HostEnvironmentsRequest, v1::HostEnvironmentsResponse>>
      stream_;
  std::vector<std::unique_ptr<HostedEnvironment>> envs_;
  v1::EnvironmentSpec spec_;
  bool seeded_resets_ = false;
  std::thread thread_;
  mutable absl::Mutex mu_;  // one write at a time (a reply, or WritesDone from Close)
  bool writes_done_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status status_ ABSL_GUARDED_BY(mu_);
  int64_t commands_ ABSL_GUARDED_BY(mu_) = 0;
};

// Registers `options.name` and serves `options.slots` environments made by `factory`. Errors:
// the server's (INVALID_ARGUMENT for a bad name or spec, ALREADY_EXISTS, PERMISSION_DENIED
// without an admin token, UNAVAILABLE).
absl::StatusOr<std::unique_ptr<EnvironmentHost>> Host(
    Client& client, const HostOptions& options,
    const std::function<std::unique_ptr<HostedEnvironment>()>& factory);

}  // namespace cadp

#endif  // CADP_CLIENTS_CPP_HOST_H_
