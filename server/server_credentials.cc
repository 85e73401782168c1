#include "server/server_credentials.h"

#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "grpc/grpc_security.h"
#include "grpcpp/security/auth_metadata_processor.h"

namespace cadp {
namespace {

// grpc::ServerCredentials over core credentials that this process configured itself (the C++
// factories hide theirs). gRPC's Server adds a port through the private virtual AddPortToServer.
class CoreServerCredentials final : public grpc::ServerCredentials {
 public:
  explicit CoreServerCredentials(grpc_server_credentials* credentials)
      : credentials_(credentials) {}
  ~CoreServerCredentials() override { grpc_server_credentials_release(credentials_); }
  CoreServerCredentials(const CoreServerCredentials&) = delete;
  CoreServerCredentials& operator=(const CoreServerCredentials&) = delete;

  // Ignored: MakeServerCredentials sets the token processor on the core credentials.
  void SetAuthMetadataProcessor(const std::shared_ptr<grpc::AuthMetadataProcessor>&) override {}

 private:
  int AddPortToServer(const std::string& address, grpc_server* server) override {
    return grpc_server_add_http2_port(server, address.c_str(), credentials_);
  }

  grpc_server_credentials* credentials_;
};

absl::string_view SliceView(const grpc_slice& slice) {
  return absl::string_view(reinterpret_cast<const char*>(GRPC_SLICE_START_PTR(slice)),
                           GRPC_SLICE_LENGTH(slice));
}

// gRPC core's processor: called once per call with its client metadata, on a gRPC thread; the
// check is short, so it answers at once.
void ProcessTokens(void* state, grpc_auth_context* /*context*/, const grpc_metadata* metadata,
                   size_t count, grpc_process_auth_metadata_done_cb done, void* user_data) {
  const TokenTable& tokens = *static_cast<const TokenTable*>(state);
  absl::string_view method;
  const grpc_metadata* authorization = nullptr;
  for (size_t i = 0; i < count; ++i) {
    const absl::string_view key = SliceView(metadata[i].key);
    if (key == ":path") method = SliceView(metadata[i].value);
    if (key == "authorization") authorization = &metadata[i];
  }
  const grpc::Status status =
      Authorize(tokens, method, authorization == nullptr ? "" : SliceView(authorization->value));
  done(user_data, authorization, authorization == nullptr ? 0 : 1, nullptr, 0,
       static_cast<grpc_status_code>(status.error_code()),
       status.ok() ? nullptr : status.error_message().c_str());
}

absl::StatusOr<std::string> ReadPem(absl::string_view flag, const std::string& path) {
  absl::StatusOr<std::string> pem = ReadSecurityFile(flag, path);
  if (pem.ok() && !absl::StrContains(*pem, "-----BEGIN ")) {
    return absl::InvalidArgumentError(absl::StrCat(flag, ": ", path, " is not a PEM file"));
  }
  return pem;
}

absl::StatusOr<grpc_server_credentials*> CoreCredentials(const SecurityOptions& options) {
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("--tls_cert and --tls_key go together");
  }
  if (!options.tls()) {
    if (!options.tls_client_ca_file.empty()) {
      return absl::InvalidArgumentError("--tls_client_ca needs --tls_cert and --tls_key");
    }
    return grpc_insecure_server_credentials_create();
  }
  absl::StatusOr<std::string> cert = ReadPem("--tls_cert", options.tls_cert_file);
  if (!cert.ok()) return cert.status();
  absl::StatusOr<std::string> key = ReadPem("--tls_key", options.tls_key_file);
  if (!key.ok()) return key.status();
  std::string client_ca;
  if (!options.tls_client_ca_file.empty()) {
    absl::StatusOr<std::string> ca = ReadPem("--tls_client_ca", options.tls_client_ca_file);
    if (!ca.ok()) return ca.status();
    client_ca = *std::move(ca);
  }
  // gRPC copies the key material.
  grpc_ssl_pem_key_cert_pair pair{key->c_str(), cert->c_str()};
  return grpc_ssl_server_credentials_create_ex(
      client_ca.empty() ? nullptr : client_ca.c_str(), &pair, 1,
      client_ca.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                        : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY,
      nullptr);
}

}  // namespace

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const SecurityOptions& options) {
  std::unique_ptr<TokenTable> tokens;
  if (!options.auth_token_file.empty()) {
    absl::StatusOr<TokenTable> table = TokenTable::ReadFile(options.auth_token_file);
    if (!table.ok()) return table.status();
    tokens = std::make_unique<TokenTable>(*std::move(table));
  }
  absl::StatusOr<grpc_server_credentials*> core = CoreCredentials(options);
  if (!core.ok()) return core.status();
  if (tokens != nullptr) {
    // The core credentials own the table from here: gRPC calls `destroy` when it lets them go.
    grpc_server_credentials_set_auth_metadata_processor(
        *core, grpc_auth_metadata_processor{
                   ProcessTokens, [](void* state) { delete static_cast<TokenTable*>(state); },
                   tokens.release()});
  }
  return std::make_shared<CoreServerCredentials>(*core);
}

}  // namespace cadp
