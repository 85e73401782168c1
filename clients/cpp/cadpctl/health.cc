// cadpctl health: the server's own state (the container's HEALTHCHECK).
#include <iostream>

#include "clients/cpp/cadpctl/commands.h"
#include "clients/cpp/cadpctl/output.h"

namespace cadp::cadpctl {
namespace {

int Health(Client& client) {
  auto status = client.Health();
  if (!status.ok()) return Fail(status.status());
  std::cout << *status << "\n";
  return *status == "SERVING" ? 0 : 1;
}

}  // namespace

CommandGroup ServerCommands() {
  return {"Server", {{"health", "", "exit 0 when the server is SERVING", {}, [](Invocation& in) {
                        return Health(in.client());
                      }}}};
}

}  // namespace cadp::cadpctl
