// Fuzzes the three services' request handling in-process: a fresh CadpServer per input (its own
// data dir holding a copy of the fixture run tests/fixtures/runs/qplex_cadp-3m-v1, so Act,
// GetAttention, ExportPolicy, Evaluate and RestoreRun reach a trained network), driven through
// its in-process channel with raw request bytes. Input: up to kMaxCalls calls, each one byte
// choosing the unary method (of all the services' unary methods, in descriptor order), two bytes
// of length (little-endian) and the serialized request. The streams are left to the Python
// tests: WatchRun to tests/python/test_fuzz.py, HostEnvironments to tests/python/test_hosted.py.
// Properties: every call finishes within its deadline with a deliberate status: never UNKNOWN,
// INTERNAL, UNAVAILABLE or DATA_LOSS (test_fuzz.py's bug codes), never a hang; the server shuts
// down cleanly after each input. A fresh server per input makes every finding reproduce from its
// input alone.
#include <unistd.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <future>
#include <memory>
#include <string>
#include <vector>

#include "cadp/v1/environment.grpc.pb.h"
#include "cadp/v1/policy.grpc.pb.h"
#include "cadp/v1/training.grpc.pb.h"
#include "fuzz/check.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/stubs/logging.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "server/server.h"

namespace {

namespace fs = std::filesystem;

constexpr int kMaxCalls = 16;
// Generous: the slowest deliberate answers (a pause waiting for an iteration boundary, a test
// episode) take well under a second here, even under ASan.
constexpr int kDeadlineS = 60;

// "/cadp.v1.TrainingService/CreateRun", ... for every unary method.
std::vector<std::string> UnaryMethods() {
  std::vector<std::string> methods;
  for (const char* name :
       {"cadp.v1.EnvironmentService", "cadp.v1.PolicyService", "cadp.v1.TrainingService"}) {
    const google::protobuf::ServiceDescriptor* service =
        google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(name);
    FUZZ_CHECK(service != nullptr, "no service %s", name);
    for (int m = 0; m < service->method_count(); ++m) {
      const google::protobuf::MethodDescriptor* method = service->method(m);
      if (method->client_streaming() || method->server_streaming()) continue;
      methods.push_back("/" + service->full_name() + "/" + method->name());
    }
  }
  return methods;
}

bool IsBug(grpc::StatusCode code) {
  return code == grpc::StatusCode::UNKNOWN || code == grpc::StatusCode::INTERNAL ||
         code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::DATA_LOSS;
}

grpc::Status Call(grpc::GenericStub& stub, const std::string& method, const std::string& request) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(kDeadlineS));
  grpc::Slice slice(request);
  grpc::ByteBuffer request_buffer(&slice, 1), response;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, method, grpc::StubOptions(), &request_buffer, &response,
                 [&done](grpc::Status status) { done.set_value(std::move(status)); });
  return done.get_future().get();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::vector<std::string> methods = UnaryMethods();
  // Requests with invalid UTF-8 in a string field are refused (INTERNAL would be a finding); the
  // protobuf library also logs each one, which would flood the output.
  static const bool quiet = (google::protobuf::SetLogHandler(nullptr), true);
  (void)quiet;
  static int input = 0;
  const fs::path dir = fs::temp_directory_path() /
                       ("cadp-fuzz-services-" + std::to_string(getpid()) + "-" +
                        std::to_string(input++));
  fs::create_directories(dir / "runs");
  fs::copy(fs::path(CADP_FIXTURE_RUN), dir / "runs" / "fixture", fs::copy_options::recursive);

  cadp::ServerOptions options;
  options.address = "127.0.0.1:0";
  options.data_dir = dir.string();
  options.max_environments = 8;
  options.max_runs = 2;
  options.max_run_memory_mb = 256;
  options.max_sessions = 16;
  options.rpc_threads = 2;
  options.rpc_queue = 4;
  options.shutdown_grace = absl::Milliseconds(500);
  auto server = cadp::CadpServer::Start(options);
  FUZZ_CHECK(server.ok(), "the server does not start: %s", server.status().ToString().c_str());
  grpc::GenericStub stub((*server)->InProcessChannel());

  size_t at = 0;
  for (int call = 0; call < kMaxCalls && at + 3 <= size; ++call) {
    const std::string& method = methods[data[at] % methods.size()];
    const size_t length = std::min<size_t>(data[at + 1] | data[at + 2] << 8, size - at - 3);
    const std::string request(reinterpret_cast<const char*>(data) + at + 3, length);
    at += 3 + length;
    const grpc::Status status = Call(stub, method, request);
    FUZZ_CHECK(!IsBug(status.error_code()) &&
                   status.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED,
               "%s answered %d: %s", method.c_str(), static_cast<int>(status.error_code()),
               status.error_message().c_str());
  }
  (*server)->Shutdown();
  server->reset();
  fs::remove_all(dir);
  return 0;
}
