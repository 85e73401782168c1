// cadpctl's command groups, one file each; main.cc lists them in this order.
#ifndef CADP_CLIENTS_CPP_CADPCTL_COMMANDS_H_
#define CADP_CLIENTS_CPP_CADPCTL_COMMANDS_H_

#include "clients/cpp/cadpctl/command.h"

namespace cadp::cadpctl {

CommandGroup ServerCommands();       // health.cc: health
CommandGroup EnvironmentCommands();  // environments.cc: scenarios, env-spec, env-random, env-script
CommandGroup RunCommands();          // runs.cc: train, watch, runs, eval, metrics, run control
CommandGroup PolicyCommands();       // policy.cc: attention, act, session-q, policy-q
CommandGroup ExportCommands();       // export.cc: export

}  // namespace cadp::cadpctl

#endif  // CADP_CLIENTS_CPP_CADPCTL_COMMANDS_H_
