// cadpctl: the command-line client of cadp-server. `cadpctl help` lists the commands (the table
// is the command groups of commands.h); `cadpctl COMMAND --help` shows one command's flags.
//
// Exit status: the command's (0 on success, 1 when a call fails), 2 for a usage error (an
// unknown command or flag, a missing argument or value).
#include <iostream>
#include <vector>

#include "clients/cpp/cadpctl/command.h"
#include "clients/cpp/cadpctl/commands.h"

int main(int argc, char** argv) {
  namespace ctl = cadp::cadpctl;
  const std::vector<ctl::CommandGroup> table = {ctl::ServerCommands(), ctl::EnvironmentCommands(),
                                                ctl::RunCommands(), ctl::PolicyCommands(),
                                                ctl::ExportCommands()};
  ctl::Parsed parsed = ctl::ParseCommandLine(table, argc, argv);
  switch (parsed.kind) {
    case ctl::Parsed::kRun:
      return parsed.invocation->Run();
    case ctl::Parsed::kHelp:
      std::cout << (parsed.show_list ? ctl::CommandList(table)
                                     : ctl::CommandHelp(*parsed.help_for));
      return 0;
    case ctl::Parsed::kUsageError:
      break;
  }
  if (!parsed.error.empty()) std::cerr << "cadpctl: " << parsed.error << "\n";
  if (parsed.show_list) std::cerr << ctl::CommandList(table);
  if (parsed.help_for != nullptr) std::cerr << ctl::CommandHelp(*parsed.help_for);
  return 2;
}
