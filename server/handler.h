// Unary handler plumbing shared by the services: refuse calls while the server drains, run the
// body, and finish the call with its absl::Status through ToGrpcStatus (design section 5). A body
// that runs out of memory finishes its call with RESOURCE_EXHAUSTED instead of ending the server.
#ifndef CADP_SERVER_HANDLER_H_
#define CADP_SERVER_HANDLER_H_

#include <atomic>
#include <new>
#include <thread>
#include <utility>

#include "grpcpp/server_context.h"
#include "grpcpp/support/server_callback.h"
#include "server/executor.h"
#include "server/grpc_status.h"

namespace cadp {

template <typename Body>
grpc::Status RunBody(Body& body) {
  try {
    return ToGrpcStatus(body());
  } catch (const std::bad_alloc&) {
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, "the server ran out of memory");
  }
}

// Runs `body` (returning absl::Status) inline on the gRPC callback thread: for short work.
template <typename Body>
grpc::ServerUnaryReactor* Handle(grpc::CallbackServerContext* ctx,
                                 const std::atomic<bool>* draining, Body&& body) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (draining->load()) {
    reactor->Finish(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
  } else {
    reactor->Finish(RunBody(body));
  }
  return reactor;
}

// Runs `body` on one of `executor`'s workers and finishes from there: for calls that wait (on a
// run's worker, or for test episodes), so they never block gRPC's callback threads. A call that
// finds the executor full is finished at once with RESOURCE_EXHAUSTED, one still queued at
// shutdown with UNAVAILABLE. The request and response stay valid until Finish.
template <typename Body>
grpc::ServerUnaryReactor* HandleAsync(grpc::CallbackServerContext* ctx,
                                      const std::atomic<bool>* draining, Executor* executor,
                                      Body body) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (draining->load()) {
    reactor->Finish(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
    return reactor;
  }
  const absl::Status queued =
      executor->Submit([reactor, body = std::move(body)](const absl::Status& admitted) mutable {
        reactor->Finish(admitted.ok() ? RunBody(body) : ToGrpcStatus(admitted));
      });
  if (!queued.ok()) reactor->Finish(ToGrpcStatus(queued));
  return reactor;
}

// For a streaming reactor's OnDone: ends the reactor's own thread, which may be the caller
// (OnDone runs right after the thread's Finish) or not (a gRPC thread), before `delete this`.
inline void JoinOrDetach(std::thread& thread) {
  if (!thread.joinable()) return;
  if (thread.get_id() == std::this_thread::get_id()) {
    thread.detach();
  } else {
    thread.join();
  }
}

}  // namespace cadp

#endif  // CADP_SERVER_HANDLER_H_
