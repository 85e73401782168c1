// cadpctl's command table and its command-line parser.
//
// A Command is a row of the table: its name, its positional arguments, a one-line help, the flags
// it takes and the handler that runs it. Each command group (health.cc, environments.cc, runs.cc,
// policy.cc, export.cc) returns its rows; main.cc joins them into the table, parses the command
// line against it and runs the handler. A command accepts only its own flags and the common ones
// (--address, --timeout_s, and --tls_ca, --tls_cert, --tls_key, --token for a secured server);
// any other flag is a usage error that names the commands taking it.
//
// Why a hand parser rather than ABSL_FLAG: absl flags are one process-wide namespace, so every
// command accepted every flag (`cadpctl health --episodes 3` ran), and a per-command --help
// needed a second registry anyway. Each value is still parsed by absl::ParseFlag of its type, so
// `--episodes=K`, `--episodes K`, `-episodes K`, `--json`, `--json=false`, `--nojson` and `--`
// read exactly as they did under absl.
//
// Not thread-safe; built and used once by main().
//
// Example:
//   Command{"env-spec", "NAME", "one scenario's spec",
//           {{"json", FlagType::kBool, "false", "", "print JSON"}},
//           [](Invocation& in) { return EnvSpec(in.client(), in.arg(0), in.Bool("json")); }};
#ifndef CADP_CLIENTS_CPP_CADPCTL_COMMAND_H_
#define CADP_CLIENTS_CPP_CADPCTL_COMMAND_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "clients/cpp/client.h"

namespace cadp::cadpctl {

// The type of a flag's value, parsed as absl::ParseFlag parses that type. kList collects every
// occurrence (`--set a=1 --set b=2`); the others keep the last one.
enum class FlagType { kBool, kInt32, kInt64, kUint64, kDouble, kString, kList };

// One flag a command takes.
struct FlagSpec {
  std::string name;           // without dashes: "episodes"
  FlagType type;              //
  std::string default_value;  // as text ("10", "false", ""); a kList starts empty
  std::string value_name;     // the usage's placeholder ("K" in --episodes=K); unused for kBool
  std::string help;           // one line
};

class Invocation;

// A row of the command table.
struct Command {
  std::string name;                     // "env-random"
  std::string usage;                    // its positional arguments, space-separated: "NAME"
  std::string help;                     // one line
  std::vector<FlagSpec> flags;          // its own flags, in the order the help lists them
  std::function<int(Invocation&)> run;  // returns the exit status
  std::string details = "";             // optional further help lines, after the flags
};

// A group of commands, listed together under its title by `cadpctl help`.
struct CommandGroup {
  std::string title;  // "Runs"
  std::vector<Command> commands;
};

// The flags that every command takes (the server's address, each call's deadline, TLS files and
// the token).
const std::vector<FlagSpec>& CommonFlags();

// A parsed command line: the command, its positional arguments and the value of each of its
// flags. The typed getters abort (CADP_CHECK) on a flag the command does not declare: a handler
// reads only the flags its row lists.
class Invocation {
 public:
  Invocation(const Command& command, std::vector<std::string> args,
             std::map<std::string, std::string> values,
             std::map<std::string, std::vector<std::string>> lists);

  // Runs the command's handler; returns its exit status.
  int Run() { return command_->run(*this); }

  const std::string& command() const { return command_->name; }
  const std::string& arg(int i) const { return args_.at(i); }

  bool Bool(const std::string& name) const;
  int32_t Int32(const std::string& name) const;
  int64_t Int64(const std::string& name) const;
  uint64_t Uint64(const std::string& name) const;
  double Double(const std::string& name) const;
  const std::string& String(const std::string& name) const;
  const std::vector<std::string>& List(const std::string& name) const;

  // The server's client, made on first use from --address and --timeout_s.
  Client& client();

 private:
  const FlagSpec& Spec(const std::string& name, FlagType type) const;

  const Command* command_;
  std::vector<std::string> args_;
  std::map<std::string, std::string> values_;
  std::map<std::string, std::vector<std::string>> lists_;
  std::unique_ptr<Client> client_;
};

// What the command line asks for.
struct Parsed {
  enum Kind { kRun, kHelp, kUsageError } kind = kUsageError;
  std::unique_ptr<Invocation> invocation;  // kRun
  const Command* help_for = nullptr;       // kHelp, kUsageError: the command whose help to show
  bool show_list = false;                  // kHelp, kUsageError: show the list of commands
  std::string error;                       // kUsageError: what is wrong ("" when no command)
};

// Parses argv (argv[0] the program) against the commands of `table`. `cadpctl help [CMD]` and
// `--help` anywhere before `--` ask for help; the first positional argument is the command.
Parsed ParseCommandLine(const std::vector<CommandGroup>& table, int argc, char** argv);

// The list of commands, one line each under its group's title, and the common flags.
std::string CommandList(const std::vector<CommandGroup>& table);
// One command's usage line, help, flags with their defaults, and the common flags.
std::string CommandHelp(const Command& command);

}  // namespace cadp::cadpctl

#endif  // CADP_CLIENTS_CPP_CADPCTL_COMMAND_H_
