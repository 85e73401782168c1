// The server's transport security: plain or TLS (optionally mutual), with or without tokens.
//
// MakeServerCredentials() builds the credentials of the listening port. With a TokenTable, every
// call passes Authorize() (auth.h) before any handler runs, health and reflection included: the
// check is gRPC core's auth metadata processor, set on the core credentials directly because the
// C++ InsecureServerCredentials() refuses a processor (it asserts), and plain connections need
// tokens too. The processor sees the call's :path and its authorization metadata, answers with
// Authorize's status, and removes the authorization metadata from the call, so no handler sees
// or logs a token.
//
// With tls_client_ca_file, a client must present a certificate that this CA signed (mutual
// TLS); the handshake fails otherwise.
//
// Example:
//   SecurityOptions security{.tls_cert_file = "server.pem", .tls_key_file = "server.key"};
//   ASSIGN_OR_RETURN(auto credentials, MakeServerCredentials(security));
//   builder.AddListeningPort(address, credentials, &port);
#ifndef CADP_SERVER_SERVER_CREDENTIALS_H_
#define CADP_SERVER_SERVER_CREDENTIALS_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/security/server_credentials.h"
#include "server/auth.h"

namespace cadp {

struct SecurityOptions {
  // PEM files; cert and key together turn TLS on. The client CA (optional, needs TLS) turns on
  // mutual TLS: a client certificate signed by it is required and verified.
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;
  // One `<role> <token>` per line (auth.h); empty: no tokens, every call is let in.
  std::string auth_token_file;

  bool tls() const { return !tls_cert_file.empty(); }
};

// The listening port's credentials. INVALID_ARGUMENT for a cert without a key (or the reverse),
// a client CA without TLS, or files that are not PEM; NOT_FOUND for a file that cannot be read;
// the token file's errors (TokenTable::ReadFile). The token table lives as long as gRPC holds
// the credentials.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const SecurityOptions& options);

}  // namespace cadp

#endif  // CADP_SERVER_SERVER_CREDENTIALS_H_
