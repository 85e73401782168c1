// CadpServer: the gRPC server process's services, health and reflection, and graceful shutdown.
//
// Start() opens the runs stored in the data dir (runs that were running come back paused at
// their latest checkpoint), binds the address, registers EnvironmentService, PolicyService and
// TrainingService,
// the gRPC health service (SERVING once started, NOT_SERVING while draining) and server reflection
// (v1alpha, what Debian's gRPC 1.51 serves; buf curl falls back to it).
// Unary calls that block (on a run's worker, for test episodes) run on a fixed Executor of
// `rpc_threads` workers with `rpc_queue` places to wait; server streams are reactors outside it.
// Shutdown() may be called from any thread except a gRPC handler or a signal handler (main.cc
// calls it from a signal-watcher thread); it drains for at most the grace period.
//
// Example:
//   ASSIGN_OR_RETURN(auto server, CadpServer::Start(options));
//   server->Wait();  // until Shutdown()
#ifndef CADP_SERVER_SERVER_H_
#define CADP_SERVER_SERVER_H_

#include <atomic>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "grpcpp/channel.h"
#include "grpcpp/server.h"
#include "server/environment_pool.h"
#include "server/executor.h"
#include "server/run_manager.h"
#include "server/server_credentials.h"

namespace cadp {

struct ServerOptions {
  // host:port; port 0 picks a free port (see CadpServer::address()).
  std::string address = "127.0.0.1:50051";
  std::string data_dir = "./var/cadp";
  int max_environments = 1024;
  // Largest request or response in bytes.
  int max_message_bytes = 64 << 20;
  // How long Shutdown() lets calls in flight finish before cancelling them.
  absl::Duration shutdown_grace = absl::Seconds(5);
  // Most training runs RUNNING at once.
  int max_runs = 4;
  // Most memory one run may need (EstimateRunMemory at CreateRun); 0: 3/4 of the machine's.
  int64_t max_run_memory_mb = 0;
  // Client sessions of PolicyService.Act idle this long expire.
  absl::Duration session_ttl = absl::Minutes(10);
  // Most PolicyService sessions open at once.
  int max_sessions = 10000;
  // Worker threads for the unary calls that block (Executor), and how many such calls may wait
  // for one; a call beyond both is RESOURCE_EXHAUSTED.
  int rpc_threads = 8;
  int rpc_queue = 64;
  // TLS and tokens (server_credentials.h); none by default.
  SecurityOptions security;
  // Listen beyond loopback without tokens or mutual TLS: refused unless this is set.
  bool insecure_listen = false;
};

class CadpServer {
 public:
  // Creates the data dir if needed and starts serving. INVALID_ARGUMENT for bad options (TLS
  // and token files included, see MakeServerCredentials), NOT_FOUND for an unreadable TLS or
  // token file, FAILED_PRECONDITION for a non-loopback address without tokens or mutual TLS
  // (unless insecure_listen), UNAVAILABLE when the address cannot be bound, PERMISSION_DENIED
  // for an unwritable data dir.
  static absl::StatusOr<std::unique_ptr<CadpServer>> Start(const ServerOptions& options);

  ~CadpServer();
  CadpServer(const CadpServer&) = delete;
  CadpServer& operator=(const CadpServer&) = delete;

  // The bound address with the actual port.
  const std::string& address() const { return address_; }

  // Health NOT_SERVING, new calls UNAVAILABLE, blocking calls still queued answered UNAVAILABLE
  // and the running ones finished, every running run checkpointed and paused, then gRPC shutdown
  // with the grace deadline. Idempotent.
  void Shutdown();
  // Blocks until the server has shut down.
  void Wait();
  // A channel to this server inside the process, with no network and no credentials in between
  // (the in-process way in of fuzz/fuzz_services.cc). Valid until Shutdown().
  std::shared_ptr<grpc::Channel> InProcessChannel();

 private:
  CadpServer() = default;

  struct Services;
  ServerOptions options_;
  std::string address_;
  std::atomic<bool> draining_{false};
  std::unique_ptr<EnvironmentPool> pool_;
  std::unique_ptr<RunManager> runs_;
  // Before services_: the services' calls run on it, so it is destroyed (joined) after them.
  std::unique_ptr<Executor> executor_;
  std::unique_ptr<Services> services_;
  std::unique_ptr<grpc::Server> server_;
};

}  // namespace cadp

#endif  // CADP_SERVER_SERVER_H_
