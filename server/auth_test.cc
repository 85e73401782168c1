#include "server/auth.h"

#include <filesystem>
#include <set>
#include <string>

#include "cadp/v1/environment.pb.h"
#include "cadp/v1/policy.pb.h"
#include "cadp/v1/tensor.pb.h"
#include "cadp/v1/training.pb.h"
#include "gmock/gmock.h"
#include "google/protobuf/descriptor.h"
#include "grpc/health/v1/health.pb.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

constexpr char kAdmin[] = "admin-0123456789abcdef";
constexpr char kRead[] = "read-0123456789abcdef";

TokenTable Tokens() {
  auto tokens = TokenTable::Parse(
      "# cadp tokens\n"
      "\n"
      "admin admin-0123456789abcdef   # the operator\n"
      "read\tread-0123456789abcdef\n");
  EXPECT_TRUE(tokens.ok()) << tokens.status();
  return *tokens;
}

std::string Bearer(const std::string& token) { return "Bearer " + token; }

TEST(TokenTableTest, ParsesRolesCommentsAndBlankLines) {
  TokenTable tokens = Tokens();
  EXPECT_EQ(tokens.size(), 2u);
  EXPECT_EQ(tokens.Find(kAdmin), Role::kAdmin);
  EXPECT_EQ(tokens.Find(kRead), Role::kRead);
  EXPECT_EQ(tokens.Find(""), std::nullopt);
  // Prefixes and extensions of a token are other tokens.
  EXPECT_EQ(tokens.Find("admin-0123456789abcde"), std::nullopt);
  EXPECT_EQ(tokens.Find("admin-0123456789abcdef0"), std::nullopt);
}

TEST(TokenTableTest, RejectsBadLinesWithoutEchoingTheToken) {
  const std::string secret = "s3cret-s3cret-s3cret";
  for (const std::string& text : std::vector<std::string>{
           "owner " + secret + "\n", "admin\n", "admin " + secret + " extra\n", "read short\n",
           "admin " + secret + "\nread " + secret + "\n", "# nothing\n\n", std::string()}) {
    auto tokens = TokenTable::Parse(text);
    ASSERT_FALSE(tokens.ok()) << text;
    EXPECT_EQ(tokens.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(tokens.status().message()), Not(HasSubstr(secret)));
  }
  EXPECT_THAT(
      std::string(TokenTable::Parse("# a\nadmin " + secret + "\nread x\n").status().message()),
      HasSubstr("line 3"));
}

TEST(TokenTableTest, ReadFileNamesTheFlagAndPath) {
  auto tokens = TokenTable::ReadFile("/nonexistent/cadp_tokens");
  EXPECT_EQ(tokens.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(tokens.status().message()), HasSubstr("--auth_token_file"));
  EXPECT_THAT(std::string(tokens.status().message()), HasSubstr("/nonexistent/cadp_tokens"));
}

TEST(AuthorizeTest, CodesForMissingWrongReadAndAdminTokens) {
  TokenTable tokens = Tokens();
  const std::string create = "/cadp.v1.TrainingService/CreateRun";
  const std::string list = "/cadp.v1.TrainingService/ListRuns";
  EXPECT_EQ(Authorize(tokens, create, "").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Authorize(tokens, list, "").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Authorize(tokens, list, Bearer("wrong-0123456789abcdef")).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Authorize(tokens, list, "Basic " + std::string(kAdmin)).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Authorize(tokens, list, kAdmin).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  const grpc::Status denied = Authorize(tokens, create, Bearer(kRead));
  EXPECT_EQ(denied.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(denied.error_message(),
              HasSubstr("cadp.v1.TrainingService/CreateRun needs the admin"));
  EXPECT_THAT(denied.error_message(), Not(HasSubstr(kRead)));
  EXPECT_TRUE(Authorize(tokens, list, Bearer(kRead)).ok());
  EXPECT_TRUE(Authorize(tokens, list, "bearer " + std::string(kRead)).ok());
  EXPECT_TRUE(Authorize(tokens, create, Bearer(kAdmin)).ok());
  // Health is open; an RPC the table does not know needs admin.
  EXPECT_TRUE(Authorize(tokens, "/grpc.health.v1.Health/Check", "").ok());
  EXPECT_EQ(Authorize(tokens, "/cadp.v1.TrainingService/NewRpc", Bearer(kRead)).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_TRUE(Authorize(tokens, "/cadp.v1.TrainingService/NewRpc", Bearer(kAdmin)).ok());
}

TEST(MethodRolesTest, ReadMayLookButNotChange) {
  for (const char* method :
       {"EnvironmentService/ListScenarios", "TrainingService/ListRuns", "TrainingService/GetRun",
        "TrainingService/WatchRun", "TrainingService/GetMetrics", "PolicyService/Act",
        "PolicyService/GetAttention", "PolicyService/ExportPolicy"}) {
    EXPECT_EQ(RequiredRole(std::string("/cadp.v1.") + method), Role::kRead) << method;
  }
  for (const char* method :
       {"TrainingService/CreateRun", "TrainingService/StartRun", "TrainingService/StopRun",
        "TrainingService/DeleteRun", "TrainingService/RestoreRun", "TrainingService/SaveCheckpoint",
        "EnvironmentService/CreateEnvironments", "EnvironmentService/StepEnvironments",
        "EnvironmentService/CloseEnvironments"}) {
    EXPECT_EQ(RequiredRole(std::string("/cadp.v1.") + method), Role::kAdmin) << method;
  }
  EXPECT_EQ(RequiredRole("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"),
            Role::kRead);
}

// Every method of every service in protos/cadp/v1 (and gRPC's health service, compiled into
// cadp_proto) has a row, and every row but reflection's names a real method: a new RPC cannot
// be open, or closed to read clients, by accident.
TEST(MethodRolesTest, EveryProtoMethodHasARow) {
  std::set<std::string> rows;
  for (const MethodRole& row : MethodRoles()) {
    EXPECT_TRUE(rows.insert(std::string(row.method)).second) << "listed twice: " << row.method;
  }
  std::set<std::string> methods;
  std::vector<std::string> files = {"grpc/health/v1/health.proto"};
  for (const auto& entry : std::filesystem::directory_iterator(CADP_PROTO_DIR "/cadp/v1")) {
    if (entry.path().extension() == ".proto") {
      files.push_back("cadp/v1/" + entry.path().filename().string());
    }
  }
  ASSERT_GE(files.size(), 5u);
  // As server.cc does: touching a message of each file links its descriptors in (a new proto
  // file needs a line here, or the test says it is not linked).
  (void)grpc::health::v1::HealthCheckRequest::descriptor();
  (void)v1::Tensor::descriptor();
  (void)v1::CreateEnvironmentsRequest::descriptor();
  (void)v1::ActRequest::descriptor();
  (void)v1::CreateRunRequest::descriptor();
  const auto* pool = google::protobuf::DescriptorPool::generated_pool();
  for (const std::string& name : files) {
    const google::protobuf::FileDescriptor* file = pool->FindFileByName(name);
    ASSERT_NE(file, nullptr) << name << " is not linked in: touch one of its messages above";
    for (int s = 0; s < file->service_count(); ++s) {
      const google::protobuf::ServiceDescriptor* service = file->service(s);
      for (int m = 0; m < service->method_count(); ++m) {
        const std::string method = "/" + service->full_name() + "/" + service->method(m)->name();
        methods.insert(method);
        EXPECT_TRUE(rows.count(method)) << method << " has no row in MethodRoles() (auth.cc)";
      }
    }
  }
  EXPECT_GE(methods.size(), 25u);
  for (const std::string& row : rows) {
    if (row.rfind("/grpc.reflection.", 0) == 0) continue;
    EXPECT_TRUE(methods.count(row)) << row << " is in MethodRoles() but in no proto";
  }
}

}  // namespace
}  // namespace cadp
