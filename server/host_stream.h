// EnvironmentService.HostEnvironments: one bidirectional stream per client that hosts a scenario
// `remote/<name>` (core/envs/remote/remote_env.h, docs/hosted.md).
//
// The stream's reactor reads the registration, attaches a HostChannel (the stream's side of
// core's HostTransport) with AttachHost, and from then on routes each reply to the command that
// waits for it; commands are written by a thread of the stream's own, one write in flight, so
// the environments' calls never wait on gRPC's callback threads. When the stream ends (the host
// closes it, disconnects, is cancelled, or the server drains) the channel closes: every waiting
// command fails UNAVAILABLE at once and the scenario leaves the registry.
//
// Thread-safety: HostChannel is safe for concurrent use; the reactor is gRPC's.
#ifndef CADP_SERVER_HOST_STREAM_H_
#define CADP_SERVER_HOST_STREAM_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <map>
#include <string>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "cadp/v1/environment.grpc.pb.h"
#include "core/envs/remote/host_transport.h"
#include "core/envs/spec.h"

namespace cadp {

// The stream's side of a host: commands out, replies in.
class HostChannel final : public HostTransport {
 public:
  HostChannel() = default;

  // Queues the command for the writer and waits for its reply (HostTransport's contract).
  absl::Status Call(const HostCommand& command, absl::Duration deadline, HostReply* reply) override;

  // A reply from the host: hands it (or, when its tensors do not decode, the decoding error) to
  // the command of its slot that waits. A reply to a command no longer waited for (one past its
  // deadline) is dropped. INVALID_ARGUMENT for a slot the host does not have.
  absl::Status Deliver(const v1::HostReply& reply, const EnvironmentSpec& spec);

  // The slots commands may name (before the registration is accepted, so that commands sent
  // while it is accepted are routed; they wait until Open).
  void SetSlots(int slots);
  // Accepts the registration: `first` (the acknowledgement) goes out before any command.
  void Open(int slots, v1::HostEnvironmentsResponse first);
  // Waits until the channel is open and a message is queued for the host (true) or the channel
  // is closed (false).
  bool NextOutgoing(v1::HostEnvironmentsResponse* out);

  // Ends the channel: waiting and later calls fail UNAVAILABLE with `reason`. Idempotent (the
  // first reason stays).
  void Close(absl::string_view reason);
  bool closed() const;

 private:
  struct Waiting {
    uint64_t id = 0;
    bool done = false;
    absl::Status status;
    HostReply* reply = nullptr;
  };

  mutable absl::Mutex mu_;
  int slots_ ABSL_GUARDED_BY(mu_) = 0;
  bool open_ ABSL_GUARDED_BY(mu_) = false;
  std::map<int, Waiting*> waiting_ ABSL_GUARDED_BY(mu_);  // by slot
  std::deque<v1::HostEnvironmentsResponse> outgoing_ ABSL_GUARDED_BY(mu_);
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  std::string close_reason_ ABSL_GUARDED_BY(mu_);
};

// Starts the reactor of one HostEnvironments call. While `draining` is true it finishes at once
// with UNAVAILABLE.
grpc::ServerBidiReactor<v1::HostEnvironmentsRequest, v1::HostEnvironmentsResponse>* StartHostStream(
    const std::atomic<bool>* draining);

// Ends every live host stream with UNAVAILABLE (a draining server, after its runs paused: host
// streams never end by themselves, so shutdown would otherwise wait out its grace period).
void EndHostStreams();

}  // namespace cadp

#endif  // CADP_SERVER_HOST_STREAM_H_
