#include "clients/cpp/cadpctl/command.h"

#include <algorithm>
#include <cstdlib>
#include <optional>
#include <set>
#include <utility>

#include "absl/flags/marshalling.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/time/time.h"
#include "clients/cpp/cadpctl/output.h"
#include "core/util/logging.h"

namespace cadp::cadpctl {
namespace {

// Whether `text` is a value of `type`, as absl::ParseFlag reads it; *error says why not.
bool IsValue(FlagType type, const std::string& text, std::string* error) {
  switch (type) {
    case FlagType::kBool: {
      bool v;
      return absl::ParseFlag(text, &v, error);
    }
    case FlagType::kInt32: {
      int32_t v;
      return absl::ParseFlag(text, &v, error);
    }
    case FlagType::kInt64: {
      int64_t v;
      return absl::ParseFlag(text, &v, error);
    }
    case FlagType::kUint64: {
      uint64_t v;
      return absl::ParseFlag(text, &v, error);
    }
    case FlagType::kDouble: {
      double v;
      return absl::ParseFlag(text, &v, error);
    }
    case FlagType::kString:
    case FlagType::kList:
      return true;
  }
  return false;
}

template <typename T>
T ParseValue(const std::string& text) {
  T v{};
  std::string error;
  CADP_CHECK(absl::ParseFlag(text, &v, &error)) << text << ": " << error;
  return v;
}

bool IsHelpFlag(const std::string& arg) {
  return arg == "--help" || arg == "-help" || arg == "-h" || arg == "--helpfull";
}

// One argument of the command line: a flag (--name, --name=value, --name value, --noname) or a
// positional argument.
struct Token {
  bool is_flag = false;
  std::string text;                  // as given, for messages: "--episodes=3"
  std::string name;                  // the flag's name, "no" taken off a negated bool
  std::optional<std::string> value;  // after '=' or the next argument
  bool negated = false;              // --noname of a bool flag
};

// Splits argv into tokens. `types` (every flag of every command, by name) says which flags take
// the next argument as their value, so that `--address HOST health` finds the command "health"
// before it is known which flags the command takes. A flag no command knows takes no value; the
// check against the command reports it.
std::vector<Token> Tokenize(const std::map<std::string, FlagType>& types, int argc, char** argv,
                            bool* help) {
  std::vector<Token> tokens;
  bool flags_done = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    Token t;
    t.text = arg;
    if (flags_done || arg.size() < 2 || arg[0] != '-') {
      tokens.push_back(std::move(t));
      continue;
    }
    if (arg == "--") {
      flags_done = true;
      continue;
    }
    if (IsHelpFlag(arg)) {
      *help = true;
      continue;
    }
    t.is_flag = true;
    const std::string body = arg.substr(arg[1] == '-' ? 2 : 1);
    const size_t eq = body.find('=');
    t.name = body.substr(0, eq);
    if (eq != std::string::npos) t.value = body.substr(eq + 1);
    auto type = types.find(t.name);
    if (type == types.end() && t.name.rfind("no", 0) == 0) {
      auto positive = types.find(t.name.substr(2));
      if (positive != types.end() && positive->second == FlagType::kBool) {
        t.name = t.name.substr(2);
        t.negated = true;
        type = positive;
      }
    }
    if (type != types.end() && type->second != FlagType::kBool && !t.value && i + 1 < argc) {
      t.value = argv[++i];
      absl::StrAppend(&t.text, " ", t.value.value());
    }
    tokens.push_back(std::move(t));
  }
  return tokens;
}

const FlagSpec* FindFlag(const Command& command, const std::string& name) {
  for (const std::vector<FlagSpec>* flags : {&command.flags, &CommonFlags()}) {
    for (const FlagSpec& f : *flags) {
      if (f.name == name) return &f;
    }
  }
  return nullptr;
}

std::string FlagNames(const std::vector<FlagSpec>& flags) {
  std::vector<std::string> names;
  for (const FlagSpec& f : flags) names.push_back("--" + f.name);
  return absl::StrJoin(names, ", ");
}

// "--episodes=K", "--json", "--set a.b=v" (a list, repeated).
std::string FlagSynopsis(const FlagSpec& f) {
  if (f.type == FlagType::kBool) return "--" + f.name;
  if (f.type == FlagType::kList) return absl::StrCat("--", f.name, " ", f.value_name, " ...");
  return absl::StrCat("--", f.name, "=", f.value_name);
}

std::string UsageLine(const Command& c) {
  std::string line = absl::StrCat("cadpctl ", c.name);
  if (!c.usage.empty()) absl::StrAppend(&line, " ", c.usage);
  for (const FlagSpec& f : c.flags) absl::StrAppend(&line, " [", FlagSynopsis(f), "]");
  return line;
}

void AppendFlags(const std::vector<FlagSpec>& flags, std::string* out) {
  size_t width = 0;
  for (const FlagSpec& f : flags) width = std::max(width, FlagSynopsis(f).size());
  for (const FlagSpec& f : flags) {
    std::string text = f.help;
    if (f.type != FlagType::kList && !f.default_value.empty()) {
      absl::StrAppend(&text, " (default ", f.default_value, ")");
    }
    absl::StrAppend(out, absl::StrFormat("  %-*s  %s\n", width, FlagSynopsis(f), text));
  }
}

}  // namespace

const std::vector<FlagSpec>& CommonFlags() {
  static const std::vector<FlagSpec>* flags = new std::vector<FlagSpec>{
      {"address", FlagType::kString, "127.0.0.1:50051", "HOST:PORT", "cadp-server host:port"},
      {"timeout_s", FlagType::kDouble, "30", "SECONDS", "deadline of each call in seconds"},
      {"tls_ca", FlagType::kString, "", "PEM",
       "CA certificate of the server's TLS certificate: connect over TLS"},
      {"tls_cert", FlagType::kString, "", "PEM", "client certificate, for mutual TLS"},
      {"tls_key", FlagType::kString, "", "PEM", "key of --tls_cert"},
      {"token", FlagType::kString, "", "TOKEN",
       "sent as 'authorization: Bearer TOKEN' (default: $CADP_TOKEN)"},
  };
  return *flags;
}

Invocation::Invocation(const Command& command, std::vector<std::string> args,
                       std::map<std::string, std::string> values,
                       std::map<std::string, std::vector<std::string>> lists)
    : command_(&command),
      args_(std::move(args)),
      values_(std::move(values)),
      lists_(std::move(lists)) {}

const FlagSpec& Invocation::Spec(const std::string& name, FlagType type) const {
  const FlagSpec* spec = FindFlag(*command_, name);
  CADP_CHECK(spec != nullptr && spec->type == type)
      << "cadpctl " << command_->name << " reads --" << name << ", which its row does not declare"
      << (spec != nullptr ? " with this type" : "");
  return *spec;
}

bool Invocation::Bool(const std::string& name) const {
  Spec(name, FlagType::kBool);
  return ParseValue<bool>(values_.at(name));
}
int32_t Invocation::Int32(const std::string& name) const {
  Spec(name, FlagType::kInt32);
  return ParseValue<int32_t>(values_.at(name));
}
int64_t Invocation::Int64(const std::string& name) const {
  Spec(name, FlagType::kInt64);
  return ParseValue<int64_t>(values_.at(name));
}
uint64_t Invocation::Uint64(const std::string& name) const {
  Spec(name, FlagType::kUint64);
  return ParseValue<uint64_t>(values_.at(name));
}
double Invocation::Double(const std::string& name) const {
  Spec(name, FlagType::kDouble);
  return ParseValue<double>(values_.at(name));
}
const std::string& Invocation::String(const std::string& name) const {
  Spec(name, FlagType::kString);
  return values_.at(name);
}
const std::vector<std::string>& Invocation::List(const std::string& name) const {
  Spec(name, FlagType::kList);
  return lists_.at(name);
}

Client& Invocation::client() {
  if (client_ == nullptr) {
    ClientOptions options;
    options.timeout = absl::Seconds(Double("timeout_s"));
    options.tls_ca_file = String("tls_ca");
    options.tls_cert_file = String("tls_cert");
    options.tls_key_file = String("tls_key");
    options.token = String("token");
    absl::StatusOr<std::unique_ptr<Client>> created = Client::Create(String("address"), options);
    // Every handler starts with client(): a TLS file it cannot read ends the command here.
    if (!created.ok()) std::exit(Fail(created.status()));
    client_ = *std::move(created);
  }
  return *client_;
}

Parsed ParseCommandLine(const std::vector<CommandGroup>& table, int argc, char** argv) {
  // Every flag name has one type across the commands (checked here), so that tokenizing
  // before the command is known reads the same as tokenizing after.
  std::map<std::string, FlagType> types;
  std::map<std::string, std::vector<std::string>> owners;  // flag -> the commands taking it
  std::map<std::string, const Command*> commands;
  for (const FlagSpec& f : CommonFlags()) types[f.name] = f.type;
  for (const CommandGroup& group : table) {
    for (const Command& c : group.commands) {
      CADP_CHECK(commands.emplace(c.name, &c).second) << "two commands named " << c.name;
      for (const FlagSpec& f : c.flags) {
        auto [it, added] = types.emplace(f.name, f.type);
        CADP_CHECK(added || it->second == f.type) << "--" << f.name << " has two types";
        owners[f.name].push_back(c.name);
      }
    }
  }

  Parsed parsed;
  bool help = false;
  std::vector<Token> tokens = Tokenize(types, argc, argv, &help);
  std::vector<std::string> positional;
  for (const Token& t : tokens) {
    if (!t.is_flag) positional.push_back(t.text);
  }
  if (!positional.empty() && positional[0] == "help") {
    help = true;
    positional.erase(positional.begin());
    if (positional.size() > 1) {
      parsed.error = "help takes at most one command";
      return parsed;
    }
  }
  if (positional.empty()) {
    parsed.kind = help ? Parsed::kHelp : Parsed::kUsageError;
    parsed.show_list = true;
    return parsed;
  }
  auto found = commands.find(positional[0]);
  if (found == commands.end()) {
    parsed.error = absl::StrCat("unknown command '", positional[0], "'");
    parsed.show_list = true;
    return parsed;
  }
  const Command& command = *found->second;
  if (help) {
    parsed.kind = Parsed::kHelp;
    parsed.help_for = &command;
    return parsed;
  }
  const std::string prefix = absl::StrCat(command.name, ": ");

  std::map<std::string, std::string> values;
  std::map<std::string, std::vector<std::string>> lists;
  for (const std::vector<FlagSpec>* flags : {&command.flags, &CommonFlags()}) {
    for (const FlagSpec& f : *flags) {
      if (f.type == FlagType::kList) {
        lists[f.name];
      } else {
        values[f.name] = f.default_value;
      }
    }
  }
  for (const Token& t : tokens) {
    if (!t.is_flag) continue;
    const FlagSpec* spec = FindFlag(command, t.name);
    if (spec == nullptr) {
      std::string error = absl::StrCat(prefix, "unknown flag ", t.text);
      if (auto it = owners.find(t.name); it != owners.end()) {
        absl::StrAppend(&error, " (a flag of ", absl::StrJoin(it->second, ", "), ")");
      }
      absl::StrAppend(&error, "; ", command.name, " takes ",
                      command.flags.empty() ? "" : FlagNames(command.flags) + ", ",
                      FlagNames(CommonFlags()));
      parsed.error = error;
      return parsed;
    }
    std::string value;
    if (spec->type == FlagType::kBool) {
      if (t.negated && t.value) {
        parsed.error = absl::StrCat(prefix, t.text, ": the negative form takes no value");
        return parsed;
      }
      value = t.negated ? "false" : t.value.value_or("true");
    } else if (!t.value) {
      parsed.error =
          absl::StrCat(prefix, "--", spec->name, " needs a value (", FlagSynopsis(*spec), ")");
      return parsed;
    } else {
      value = *t.value;
    }
    std::string why;
    if (!IsValue(spec->type, value, &why)) {
      parsed.error = absl::StrCat(prefix, "--", spec->name, ": '", value, "' ",
                                  why.empty() ? "is not a valid value" : why);
      return parsed;
    }
    if (spec->type == FlagType::kList) {
      lists[spec->name].push_back(value);
    } else {
      values[spec->name] = value;
    }
  }

  std::vector<std::string> args(positional.begin() + 1, positional.end());
  const std::vector<std::string> expected = absl::StrSplit(command.usage, ' ', absl::SkipEmpty());
  if (args.size() != expected.size()) {
    parsed.error = expected.empty() ? absl::StrCat(prefix, "takes no arguments")
                                    : absl::StrCat(prefix, "expected ", command.usage);
    parsed.help_for = &command;
    return parsed;
  }
  parsed.kind = Parsed::kRun;
  parsed.invocation =
      std::make_unique<Invocation>(command, std::move(args), std::move(values), std::move(lists));
  return parsed;
}

std::string CommandList(const std::vector<CommandGroup>& table) {
  std::string out =
      "cadpctl COMMAND [ARGS] [FLAGS]: the command-line client of cadp-server.\n"
      "`cadpctl help COMMAND` or `cadpctl COMMAND --help` shows a command's flags.\n";
  size_t width = 0;
  for (const CommandGroup& group : table) {
    for (const Command& c : group.commands) {
      width = std::max(width, c.name.size() + 1 + c.usage.size());
    }
  }
  for (const CommandGroup& group : table) {
    absl::StrAppend(&out, "\n", group.title, ":\n");
    for (const Command& c : group.commands) {
      absl::StrAppend(
          &out, absl::StrFormat("  %-*s  %s\n", width, absl::StrCat(c.name, " ", c.usage), c.help));
    }
  }
  absl::StrAppend(&out, "\nEvery command takes:\n");
  AppendFlags(CommonFlags(), &out);
  return out;
}

std::string CommandHelp(const Command& command) {
  std::string out = absl::StrCat(UsageLine(command), "\n  ", command.help, "\n");
  if (!command.details.empty()) absl::StrAppend(&out, command.details);
  if (!command.flags.empty()) {
    absl::StrAppend(&out, "\nFlags:\n");
    AppendFlags(command.flags, &out);
  }
  absl::StrAppend(&out, "\nEvery command takes:\n");
  AppendFlags(CommonFlags(), &out);
  return out;
}

}  // namespace cadp::cadpctl
