// cadpctl export: a trained run's decentralized policy as an .npz policy file (docs/export.md).
#include <iostream>
#include <string>

#include "absl/strings/str_format.h"
#include "clients/cpp/cadpctl/commands.h"
#include "clients/cpp/cadpctl/output.h"
#include "clients/cpp/policy_file.h"

namespace cadp::cadpctl {
namespace {

int Export(Client& client, const std::string& run_id, const Invocation& flags) {
  const std::string out = flags.String("out");
  if (out.empty()) return Fail(absl::InvalidArgumentError("export: --out FILE is required"));
  auto policy = client.ExportPolicy(run_id);
  if (!policy.ok()) return Fail(policy.status());
  absl::Status status = WritePolicyFile(out, *policy);
  if (!status.ok()) return Fail(status);
  std::cout << absl::StrFormat("wrote %s: %d tensors, agent_kind=%s, t_env=%d\n", out,
                               policy->tensors.size(), policy->layout.agent_kind(), policy->t_env);
  return 0;
}

}  // namespace

CommandGroup ExportCommands() {
  return {"Export",
          {{"export",
            "RUN_ID",
            "the decentralized policy as an .npz file (docs/export.md)",
            {{"out", FlagType::kString, "", "FILE", "the policy file to write (required)"}},
            [](Invocation& in) { return Export(in.client(), in.arg(0), in); }}}};
}

}  // namespace cadp::cadpctl
