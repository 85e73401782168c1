#include "core/envs/matrix/matrix_games.h"

#include <string>

#include "core/envs/registry.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

// Every cell of every table, written out independently of the implementation's table.
struct Cell {
  const char* game;
  int a1, a2;
  float payoff;
};

constexpr Cell kCells[] = {
    {"nonmonotonic", 0, 0, 8},   {"nonmonotonic", 0, 1, -12}, {"nonmonotonic", 0, 2, -12},
    {"nonmonotonic", 1, 0, -12}, {"nonmonotonic", 1, 1, 0},   {"nonmonotonic", 1, 2, 0},
    {"nonmonotonic", 2, 0, -12}, {"nonmonotonic", 2, 1, 0},   {"nonmonotonic", 2, 2, 0},
    {"climbing", 0, 0, 11},      {"climbing", 0, 1, -30},     {"climbing", 0, 2, 0},
    {"climbing", 1, 0, -30},     {"climbing", 1, 1, 7},       {"climbing", 1, 2, 6},
    {"climbing", 2, 0, 0},       {"climbing", 2, 1, 0},       {"climbing", 2, 2, 5},
    {"penalty", 0, 0, 10},       {"penalty", 0, 1, 0},        {"penalty", 0, 2, -100},
    {"penalty", 1, 0, 0},        {"penalty", 1, 1, 2},        {"penalty", 1, 2, 0},
    {"penalty", 2, 0, -100},     {"penalty", 2, 1, 0},        {"penalty", 2, 2, 10},
};

TEST(MatrixGamesTest, EveryCellPaysItsTableValueAndEndsTheEpisode) {
  for (const Cell& cell : kCells) {
    auto env = MakeEnvironment(std::string("matrix/") + cell.game, EnvironmentOptions(), 1);
    ASSERT_TRUE(env.ok()) << env.status();
    (*env)->Reset();
    auto r = (*env)->Step({cell.a1, cell.a2});
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->reward, cell.payoff) << cell.game << " (" << cell.a1 << "," << cell.a2 << ")";
    EXPECT_TRUE(r->terminated);
    EXPECT_FALSE(r->truncated);
    EXPECT_FALSE(r->info.episode_limit);
  }
}

TEST(MatrixGamesTest, SpecStateAndAvailability) {
  for (const char* game : {"nonmonotonic", "climbing", "penalty"}) {
    auto env = MakeEnvironment(std::string("matrix/") + game, EnvironmentOptions(), 1);
    ASSERT_TRUE(env.ok());
    const EnvironmentSpec& s = (*env)->spec();
    EXPECT_EQ(s.n_agents, 2);
    EXPECT_EQ(s.n_actions, 3);
    EXPECT_EQ(s.episode_limit, 1);
    EXPECT_EQ(s.unit_dim, 1);
    (*env)->Reset();
    for (float v : (*env)->State()) EXPECT_EQ(v, 0.0f);
    for (uint8_t m : (*env)->AvailActions()) EXPECT_EQ(m, 1);
  }
}

TEST(MatrixGamesTest, RejectsOptions) {
  auto env = MakeEnvironment(
      "matrix/penalty",
      EnvironmentOptions(std::map<std::string, std::string>{{"sight_range", "9"}}), 1);
  EXPECT_EQ(env.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(env.status().message().find("sight_range"), std::string::npos);
}

}  // namespace
}  // namespace cadp
