#include "server/server.h"

#include <filesystem>
#include <system_error>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "core/util/logging.h"
#include "grpc/health/v1/health.pb.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "server/environment_service.h"
#include "server/host_stream.h"
#include "server/policy_service.h"
#include "server/training_service.h"

namespace cadp {
namespace {

// 127.0.0.0/8, ::1 and localhost: only this machine can connect.
bool IsLoopbackHost(absl::string_view host) {
  return host == "localhost" || absl::StartsWith(host, "127.") || host == "[::1]";
}

// Beyond loopback, anyone who reaches the port could create, delete and read runs: the server
// wants tokens or mutual TLS there, or --insecure_listen to say it is meant.
absl::Status CheckExposure(const ServerOptions& options) {
  const absl::string_view host =
      absl::string_view(options.address).substr(0, options.address.rfind(':'));
  const bool authenticated =
      !options.security.auth_token_file.empty() || !options.security.tls_client_ca_file.empty();
  if (authenticated || options.insecure_listen || IsLoopbackHost(host)) return absl::OkStatus();
  return absl::FailedPreconditionError(absl::StrCat(
      "refusing to listen on ", options.address,
      " without tokens or mutual TLS (anyone who reaches it could create, delete and read "
      "runs): give --auth_token_file (and --tls_cert/--tls_key), or --insecure_listen"));
}

}  // namespace

struct CadpServer::Services {
  Services(EnvironmentPool* pool, RunManager* runs, Executor* executor,
           const std::atomic<bool>* draining, absl::Duration session_ttl, int max_sessions)
      : environment(pool, draining),
        policy(runs, pool, draining, session_ttl, max_sessions),
        training(runs, draining, executor) {}
  EnvironmentServiceImpl environment;
  PolicyServiceImpl policy;
  TrainingServiceImpl training;
};

absl::StatusOr<std::unique_ptr<CadpServer>> CadpServer::Start(const ServerOptions& options) {
  if (options.max_environments < 1) {
    return absl::InvalidArgumentError("--max_environments must be at least 1");
  }
  if (options.max_message_bytes < 1024) {
    return absl::InvalidArgumentError("--max_message_bytes must be at least 1024");
  }
  if (options.rpc_threads < 1) {
    return absl::InvalidArgumentError("--rpc_threads must be at least 1");
  }
  if (options.rpc_queue < 0) return absl::InvalidArgumentError("--rpc_queue must not be negative");
  const size_t colon = options.address.rfind(':');
  int requested_port = -1;
  if (colon == std::string::npos ||
      !absl::SimpleAtoi(options.address.substr(colon + 1), &requested_port) || requested_port < 0 ||
      requested_port > 65535) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--address must be host:port (e.g. 127.0.0.1:50051), got '", options.address, "'"));
  }
  if (const absl::Status exposed = CheckExposure(options); !exposed.ok()) return exposed;
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials =
      MakeServerCredentials(options.security);
  if (!credentials.ok()) return credentials.status();
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(options.data_dir) / "runs", ec);
  if (ec) {
    return absl::PermissionDeniedError(
        absl::StrCat("cannot create data dir ", options.data_dir, ": ", ec.message()));
  }

  std::unique_ptr<CadpServer> server(new CadpServer());
  server->options_ = options;
  server->pool_ = std::make_unique<EnvironmentPool>(options.max_environments);
  if (options.max_runs < 1) return absl::InvalidArgumentError("--max_runs must be at least 1");
  if (options.max_run_memory_mb < 0) {
    return absl::InvalidArgumentError("--max_run_memory_mb must not be negative");
  }
  server->runs_ = std::make_unique<RunManager>(
      options.data_dir, options.max_runs,
      options.max_run_memory_mb > 0 ? options.max_run_memory_mb << 20 : DefaultRunMemoryLimit());
  server->runs_->LoadExisting();
  if (options.max_sessions < 1) {
    return absl::InvalidArgumentError("--max_sessions must be at least 1");
  }
  server->executor_ = std::make_unique<Executor>(options.rpc_threads, options.rpc_queue);
  server->services_ =
      std::make_unique<Services>(server->pool_.get(), server->runs_.get(), server->executor_.get(),
                                 &server->draining_, options.session_ttl, options.max_sessions);

  // Touch the compiled-in health descriptors: that links them into the binary, so reflection can
  // describe grpc.health.v1.Health (the default health service alone cannot; grpc#36665).
  (void)grpc::health::v1::HealthCheckRequest::descriptor();
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int selected_port = 0;
  builder.AddListeningPort(options.address, *credentials, &selected_port);
  builder.SetMaxReceiveMessageSize(options.max_message_bytes);
  builder.SetMaxSendMessageSize(options.max_message_bytes);
  builder.RegisterService(&server->services_->environment);
  builder.RegisterService(&server->services_->policy);
  builder.RegisterService(&server->services_->training);
  server->server_ = builder.BuildAndStart();
  if (server->server_ == nullptr || selected_port == 0) {
    return absl::UnavailableError(absl::StrCat(
        "cannot listen on ", options.address,
        options.security.tls() ? " (in use, not a local address, or a TLS key that does "
                                 "not match its certificate?)"
                               : " (in use, or not a local address?)"));
  }
  server->address_ = absl::StrCat(options.address.substr(0, colon), ":", selected_port);
  server->server_->GetHealthCheckService()->SetServingStatus(true);
  return server;
}

CadpServer::~CadpServer() {
  Shutdown();
  if (server_ != nullptr) server_->Wait();
}

void CadpServer::Shutdown() {
  if (server_ == nullptr || draining_.exchange(true)) return;
  CADP_LOG(INFO) << "draining: health NOT_SERVING, new calls UNAVAILABLE, grace "
                 << absl::FormatDuration(options_.shutdown_grace);
  server_->GetHealthCheckService()->SetServingStatus(false);
  // Before PauseAll: a queued StartRun or ResumeRun must not start a run after it.
  executor_->Shutdown();
  runs_->PauseAll();  // each running run writes a checkpoint and is marked paused
  EndHostStreams();   // after the runs paused: they may have needed their hosts until then
  server_->Shutdown(absl::ToChronoTime(absl::Now() + options_.shutdown_grace));
}

void CadpServer::Wait() { server_->Wait(); }

std::shared_ptr<grpc::Channel> CadpServer::InProcessChannel() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options_.max_message_bytes);
  args.SetMaxSendMessageSize(options_.max_message_bytes);
  return server_->InProcessChannel(args);
}

}  // namespace cadp
