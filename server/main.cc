// cadp-server: the gRPC server that owns environments, agent networks and training runs.
//
//   build/bin/cadp-server --address=127.0.0.1:50051 --data_dir=./var/cadp
//
// SIGINT and SIGTERM start a graceful shutdown from a watcher thread (never from inside a signal
// handler, which can deadlock gRPC); the process exits 0 once the server has drained.
#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <iostream>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/time/time.h"
#include "core/util/logging.h"
#include "core/util/parallel.h"
#include "server/server.h"

ABSL_FLAG(std::string, address, "127.0.0.1:50051",
          "host:port to listen on (port 0 picks a free one). Beyond loopback (e.g. 0.0.0.0:50051) "
          "the server refuses to start without --auth_token_file or --tls_client_ca, unless "
          "--insecure_listen.");
ABSL_FLAG(std::string, tls_cert, "",
          "PEM certificate chain of the server: with --tls_key, clients connect over TLS.");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert.");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA certificate(s): mutual TLS, every client must present a certificate it signed.");
ABSL_FLAG(std::string, auth_token_file, "",
          "File of '<role> <token>' lines ('#' comments; roles admin and read): every call but "
          "health then needs 'authorization: Bearer <token>' metadata (docs/api.md, Security).");
ABSL_FLAG(bool, insecure_listen, false,
          "Listen beyond loopback without tokens or mutual TLS: anyone who reaches the port may "
          "create, delete and read runs.");
ABSL_FLAG(std::string, data_dir, "./var/cadp", "Directory for runs, metrics and checkpoints.");
ABSL_FLAG(int, max_environments, 1024,
          "Most environments open at once (RESOURCE_EXHAUSTED beyond).");
ABSL_FLAG(int, max_message_bytes, 64 << 20, "Largest request or response in bytes.");
ABSL_FLAG(std::string, log_level, "info", "debug, info, warning or error.");
ABSL_FLAG(int, max_runs, 4, "Most training runs running at once (RESOURCE_EXHAUSTED beyond).");
ABSL_FLAG(int, max_learner_threads, 0,
          "Most threads all training runs' learner steps use together; also the learner.threads "
          "a run gets when its config leaves it 0. 0: this machine's hardware threads.");
ABSL_FLAG(int64_t, max_run_memory_mb, 0,
          "Most memory one training run may need, estimated at CreateRun (RESOURCE_EXHAUSTED "
          "beyond); 0: three quarters of this machine's memory.");
ABSL_FLAG(int, max_sessions, 10000,
          "Most PolicyService sessions open at once (RESOURCE_EXHAUSTED beyond).");
ABSL_FLAG(double, session_ttl_s, 600, "Seconds after which an idle PolicyService session expires.");
ABSL_FLAG(int, rpc_threads, 8,
          "Worker threads for the calls that wait (StartRun, PauseRun, StopRun, Evaluate, "
          "SaveCheckpoint, ...); the server's thread count does not grow with such calls.");
ABSL_FLAG(int, rpc_queue, 64,
          "Most of those calls waiting for a worker; one beyond all workers and this queue is "
          "RESOURCE_EXHAUSTED at once.");
ABSL_FLAG(
    double, shutdown_grace_s, 5.0,
    "Seconds calls in flight may take to finish after SIGTERM (keep under docker stop's 10).");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "cadp-server [--address=HOST:PORT] [--data_dir=DIR] [--tls_cert=PEM --tls_key=PEM "
      "[--tls_client_ca=PEM]] [--auth_token_file=FILE] ...");
  absl::ParseCommandLine(argc, argv);
  auto level = cadp::ParseLogSeverity(absl::GetFlag(FLAGS_log_level));
  if (!level.ok()) {
    std::cerr << "cadp-server: " << level.status().message() << "\n";
    return 2;
  }
  cadp::SetLogLevel(*level);

  // Block the shutdown signals in every thread (gRPC's threads inherit this mask); the watcher
  // thread receives them with sigwait.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  if (const int threads = absl::GetFlag(FLAGS_max_learner_threads); threads > 0) {
    cadp::SetLearnerThreadCap(threads);
  }

  cadp::ServerOptions options;
  options.address = absl::GetFlag(FLAGS_address);
  options.data_dir = absl::GetFlag(FLAGS_data_dir);
  options.max_environments = absl::GetFlag(FLAGS_max_environments);
  options.max_message_bytes = absl::GetFlag(FLAGS_max_message_bytes);
  options.shutdown_grace = absl::Seconds(absl::GetFlag(FLAGS_shutdown_grace_s));
  options.max_runs = absl::GetFlag(FLAGS_max_runs);
  options.max_run_memory_mb = absl::GetFlag(FLAGS_max_run_memory_mb);
  options.session_ttl = absl::Seconds(absl::GetFlag(FLAGS_session_ttl_s));
  options.max_sessions = absl::GetFlag(FLAGS_max_sessions);
  options.rpc_threads = absl::GetFlag(FLAGS_rpc_threads);
  options.rpc_queue = absl::GetFlag(FLAGS_rpc_queue);
  options.security.tls_cert_file = absl::GetFlag(FLAGS_tls_cert);
  options.security.tls_key_file = absl::GetFlag(FLAGS_tls_key);
  options.security.tls_client_ca_file = absl::GetFlag(FLAGS_tls_client_ca);
  options.security.auth_token_file = absl::GetFlag(FLAGS_auth_token_file);
  options.insecure_listen = absl::GetFlag(FLAGS_insecure_listen);
  auto server = cadp::CadpServer::Start(options);
  if (!server.ok()) {
    std::cerr << "cadp-server: " << server.status().message() << "\n";
    return 1;
  }
  // One stdout line, flushed, so scripts and tests can read the bound port.
  std::printf("cadp-server listening on %s (data dir %s%s%s)\n", (*server)->address().c_str(),
              options.data_dir.c_str(), options.security.tls() ? ", TLS" : "",
              options.security.auth_token_file.empty() ? "" : ", tokens");
  std::fflush(stdout);

  std::thread watcher([&] {
    cadp::SetCurrentThreadName("cadp-signals");
    int signal_number = 0;
    sigwait(&signals, &signal_number);
    CADP_LOG(INFO) << "received signal " << signal_number << "; shutting down";
    (*server)->Shutdown();
  });
  (*server)->Wait();
  watcher.join();
  server->reset();
  CADP_LOG(INFO) << "stopped";
  return 0;
}
