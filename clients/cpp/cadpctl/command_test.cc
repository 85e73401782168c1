#include "clients/cpp/cadpctl/command.h"

#include <string>
#include <vector>

#include "gtest/gtest.h"

namespace cadp::cadpctl {
namespace {

// A table shaped like cadpctl's: two groups, flags shared by name between commands.
std::vector<CommandGroup> Table() {
  const FlagSpec json{"json", FlagType::kBool, "false", "", "print JSON"};
  const FlagSpec episodes{"episodes", FlagType::kInt32, "10", "K", "episodes to play"};
  auto ok = [](Invocation&) { return 0; };
  return {
      {"Environments",
       {{"env-random",
         "NAME",
         "random play",
         {episodes, {"seed", FlagType::kUint64, "0", "S", "environment seed"}, json},
         ok}}},
      {"Runs",
       {{"train",
         "",
         "create a run",
         {{"set", FlagType::kList, "", "a.b=v", "overrides"},
          {"t_max", FlagType::kInt64, "0", "T", "steps"},
          {"watch", FlagType::kBool, "false", "", "follow it"},
          {"from_start", FlagType::kBool, "true", "", "replay first"}},
         ok},
        {"phase", "RUN_ID advising|pruning", "set the phase", {}, ok},
        {"health", "", "SERVING?", {}, ok}}},
  };
}

Parsed Parse(const std::vector<CommandGroup>& table, std::vector<std::string> args) {
  args.insert(args.begin(), "cadpctl");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return ParseCommandLine(table, static_cast<int>(argv.size()), argv.data());
}

TEST(CadpctlCommandTest, FlagsInEveryFormAbslAccepted) {
  const auto table = Table();
  for (const auto& args : std::vector<std::vector<std::string>>{
           {"env-random", "m/x", "--episodes", "7", "--seed=3", "--json"},
           {"--episodes=7", "env-random", "-seed", "3", "m/x", "--json=true"},
           {"env-random", "--json", "--episodes=0x7", "m/x", "--seed", "3"}}) {
    Parsed p = Parse(table, args);
    ASSERT_EQ(p.kind, Parsed::kRun) << p.error;
    EXPECT_EQ(p.invocation->command(), "env-random");
    EXPECT_EQ(p.invocation->arg(0), "m/x");
    EXPECT_EQ(p.invocation->Int32("episodes"), 7);
    EXPECT_EQ(p.invocation->Uint64("seed"), 3u);
    EXPECT_TRUE(p.invocation->Bool("json"));
  }
}

TEST(CadpctlCommandTest, DefaultsListsAndNegatedBools) {
  const auto table = Table();
  Parsed p = Parse(table, {"train", "--set", "a=1", "--set=b=2,c=3", "-set", "d=4",
                           "--nofrom_start", "--address", "h:1", "--timeout_s=2.5"});
  ASSERT_EQ(p.kind, Parsed::kRun) << p.error;
  EXPECT_EQ(p.invocation->List("set"), (std::vector<std::string>{"a=1", "b=2,c=3", "d=4"}));
  EXPECT_EQ(p.invocation->Int64("t_max"), 0);
  EXPECT_FALSE(p.invocation->Bool("watch"));
  EXPECT_FALSE(p.invocation->Bool("from_start"));
  EXPECT_EQ(p.invocation->String("address"), "h:1");
  EXPECT_EQ(p.invocation->Double("timeout_s"), 2.5);
  p = Parse(table, {"env-random", "m/x"});
  ASSERT_EQ(p.kind, Parsed::kRun) << p.error;
  EXPECT_EQ(p.invocation->Int32("episodes"), 10);
  EXPECT_EQ(p.invocation->String("address"), "127.0.0.1:50051");
  EXPECT_EQ(p.invocation->Double("timeout_s"), 30.0);
}

TEST(CadpctlCommandTest, AnotherCommandsFlagIsAUsageErrorThatNamesItsOwner) {
  const auto table = Table();
  Parsed p = Parse(table, {"health", "--episodes", "3"});
  EXPECT_EQ(p.kind, Parsed::kUsageError);
  EXPECT_NE(p.error.find("unknown flag --episodes 3 (a flag of env-random)"), std::string::npos)
      << p.error;
  EXPECT_NE(p.error.find("health takes --address, --timeout_s"), std::string::npos) << p.error;
  p = Parse(table, {"env-random", "m/x", "--nowatch"});
  EXPECT_EQ(p.kind, Parsed::kUsageError);
  EXPECT_NE(p.error.find("unknown flag --nowatch (a flag of train)"), std::string::npos) << p.error;
  p = Parse(table, {"env-random", "m/x", "--frobnicate"});
  EXPECT_EQ(p.kind, Parsed::kUsageError);
  EXPECT_NE(p.error.find("unknown flag --frobnicate;"), std::string::npos) << p.error;
}

TEST(CadpctlCommandTest, BadValuesArgumentsAndCommandsAreUsageErrors) {
  const auto table = Table();
  for (const auto& args :
       std::vector<std::vector<std::string>>{{"env-random", "m/x", "--episodes=ten"},
                                             {"env-random", "m/x", "--episodes"},
                                             {"env-random", "m/x", "--json=maybe"},
                                             {"env-random", "m/x", "--nojson=1"},
                                             {"env-random"},
                                             {"env-random", "m/x", "m/y"},
                                             {"phase", "run-1"},
                                             {"health", "extra"},
                                             {"frobnicate"},
                                             {}}) {
    EXPECT_EQ(Parse(table, args).kind, Parsed::kUsageError) << ::testing::PrintToString(args);
  }
  Parsed p = Parse(table, {"phase", "run-1"});
  EXPECT_EQ(p.error, "phase: expected RUN_ID advising|pruning");
  EXPECT_EQ(p.help_for->name, "phase");
  p = Parse(table, {"frobnicate"});
  EXPECT_EQ(p.error, "unknown command 'frobnicate'");
  EXPECT_TRUE(p.show_list);
}

TEST(CadpctlCommandTest, AHandlerReadsOnlyTheFlagsItsRowDeclares) {
  const auto table = Table();
  Parsed p = Parse(table, {"health"});
  ASSERT_EQ(p.kind, Parsed::kRun) << p.error;
  EXPECT_DEATH(p.invocation->Int32("episodes"), "which its row does not declare");
  p = Parse(table, {"env-random", "m/x"});
  ASSERT_EQ(p.kind, Parsed::kRun) << p.error;
  EXPECT_DEATH(p.invocation->Int64("episodes"), "with this type");
}

TEST(CadpctlCommandTest, DoubleDashEndsTheFlags) {
  const auto table = Table();
  Parsed p = Parse(table, {"phase", "--", "-run", "--help"});
  ASSERT_EQ(p.kind, Parsed::kRun) << p.error;
  EXPECT_EQ(p.invocation->arg(0), "-run");
  EXPECT_EQ(p.invocation->arg(1), "--help");
}

TEST(CadpctlCommandTest, HelpForTheListAndForOneCommand) {
  const auto table = Table();
  for (const auto& args : std::vector<std::vector<std::string>>{{"help"}, {"--help"}}) {
    Parsed p = Parse(table, args);
    EXPECT_EQ(p.kind, Parsed::kHelp);
    EXPECT_TRUE(p.show_list);
  }
  for (const auto& args : std::vector<std::vector<std::string>>{
           {"help", "train"}, {"train", "--help"}, {"--help", "train", "--bogus"}}) {
    Parsed p = Parse(table, args);
    ASSERT_EQ(p.kind, Parsed::kHelp) << ::testing::PrintToString(args);
    EXPECT_EQ(p.help_for->name, "train");
  }
  EXPECT_EQ(Parse(table, {"help", "frobnicate"}).kind, Parsed::kUsageError);

  const std::string list = CommandList(table);
  EXPECT_NE(list.find("Environments:\n  env-random NAME"), std::string::npos) << list;
  EXPECT_NE(list.find("Runs:\n"), std::string::npos) << list;
  EXPECT_NE(list.find("--address=HOST:PORT"), std::string::npos) << list;
  const std::string help = CommandHelp(table[1].commands[0]);
  EXPECT_NE(help.find("cadpctl train [--set a.b=v ...] [--t_max=T] [--watch] [--from_start]"),
            std::string::npos)
      << help;
  EXPECT_NE(help.find("replay first (default true)"), std::string::npos) << help;
  EXPECT_NE(help.find("--timeout_s=SECONDS"), std::string::npos) << help;
}

}  // namespace
}  // namespace cadp::cadpctl
