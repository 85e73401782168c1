// The behaviour regression suite: seeded short runs of each scripted policy on every combat map,
// with win rates and mean episode lengths pinned near what 200 episodes with seeds 1 and 2 gave
// (docs/environments.md, "SMAC's heuristic" table). A change to the simulator's dynamics that
// moves any map's battles shows here, map by map, before a learning curve would.
//
// Bounds: each run plays 100 episodes (seed 1). A win rate p measured over 400 episodes has a
// 100-episode standard deviation of sqrt(p (1 - p) / 100) <= 0.05; the bound is 4 of those plus
// 0.05 either side, so code built for another CPU (which rounds differently and plays other
// episodes) does not fail by chance. Mean lengths: the per-episode spread is at most about half the
// mean on these maps, so the 100-episode mean has a standard deviation of about 0.05 of the mean;
// the bound is 25% either side, plus one step.
// A shift beyond these is a change in behaviour to look at (frames, cadpctl env-script), and the
// table is re-measured with the command in docs/environments.md when the change is meant.
#include <cmath>
#include <string>

#include "core/envs/scripted.h"
#include "gtest/gtest.h"

namespace cadp::combat {
namespace {

struct Pinned {
  const char* scenario;
  const char* policy;
  double win_rate;     // over 400 episodes (seeds 1 and 2)
  double mean_length;  // steps
};

// Measured at commit ae17f70 with `cadpctl env-script <map> <policy> --episodes 200 --seed {1,2}`.
constexpr Pinned kPinned[] = {
      {"combat/3m", "random", 0.000, 30.0},
      {"combat/3m", "smac-heuristic", 0.663, 25.6},
      {"combat/3m", "focus-fire", 0.425, 24.9},
      {"combat/8m", "random", 0.000, 42.1},
      {"combat/8m", "smac-heuristic", 0.605, 30.9},
      {"combat/8m", "focus-fire", 0.827, 30.8},
      {"combat/25m", "random", 0.000, 52.0},
      {"combat/25m", "smac-heuristic", 0.385, 42.2},
      {"combat/25m", "focus-fire", 0.527, 42.3},
      {"combat/5m_vs_6m", "random", 0.000, 31.0},
      {"combat/5m_vs_6m", "smac-heuristic", 0.000, 21.7},
      {"combat/5m_vs_6m", "focus-fire", 0.003, 22.1},
      {"combat/8m_vs_9m", "random", 0.000, 39.5},
      {"combat/8m_vs_9m", "smac-heuristic", 0.030, 27.3},
      {"combat/8m_vs_9m", "focus-fire", 0.053, 28.8},
      {"combat/10m_vs_11m", "random", 0.000, 44.3},
      {"combat/10m_vs_11m", "smac-heuristic", 0.003, 29.5},
      {"combat/10m_vs_11m", "focus-fire", 0.030, 30.5},
      {"combat/27m_vs_30m", "random", 0.000, 49.8},
      {"combat/27m_vs_30m", "smac-heuristic", 0.000, 35.1},
      {"combat/27m_vs_30m", "focus-fire", 0.000, 34.7},
      {"combat/MMM", "random", 0.000, 54.6},
      {"combat/MMM", "smac-heuristic", 0.343, 62.3},
      {"combat/MMM", "focus-fire", 0.633, 61.1},
      {"combat/MMM2", "random", 0.000, 47.2},
      {"combat/MMM2", "smac-heuristic", 0.000, 34.2},
      {"combat/MMM2", "focus-fire", 0.000, 36.4},
      {"combat/2s3z", "random", 0.000, 52.2},
      {"combat/2s3z", "smac-heuristic", 0.015, 47.0},
      {"combat/2s3z", "focus-fire", 0.705, 71.8},
      {"combat/3s5z", "random", 0.000, 58.9},
      {"combat/3s5z", "smac-heuristic", 0.287, 69.1},
      {"combat/3s5z", "focus-fire", 0.420, 73.1},
      {"combat/3s5z_vs_3s6z", "random", 0.000, 55.8},
      {"combat/3s5z_vs_3s6z", "smac-heuristic", 0.022, 53.0},
      {"combat/3s5z_vs_3s6z", "focus-fire", 0.035, 55.0},
      {"combat/1c3s5z", "random", 0.000, 55.3},
      {"combat/1c3s5z", "smac-heuristic", 0.300, 62.1},
      {"combat/1c3s5z", "focus-fire", 0.272, 63.4},
      {"combat/3s_vs_3z", "random", 0.000, 66.5},
      {"combat/3s_vs_3z", "smac-heuristic", 0.000, 49.9},
      {"combat/3s_vs_3z", "focus-fire", 0.000, 53.0},
      {"combat/3s_vs_4z", "random", 0.000, 61.1},
      {"combat/3s_vs_4z", "smac-heuristic", 0.000, 36.4},
      {"combat/3s_vs_4z", "focus-fire", 0.000, 37.4},
      {"combat/3s_vs_5z", "random", 0.000, 55.0},
      {"combat/3s_vs_5z", "smac-heuristic", 0.000, 34.3},
      {"combat/3s_vs_5z", "focus-fire", 0.000, 34.7},
      {"combat/6h_vs_8z", "random", 0.000, 24.0},
      {"combat/6h_vs_8z", "smac-heuristic", 0.000, 25.5},
      {"combat/6h_vs_8z", "focus-fire", 0.000, 30.1},
      {"combat/2s_vs_1sc", "random", 0.000, 72.4},
      {"combat/2s_vs_1sc", "smac-heuristic", 0.000, 43.8},
      {"combat/2s_vs_1sc", "focus-fire", 0.000, 43.8},
      {"combat/corridor", "random", 0.000, 33.8},
      {"combat/corridor", "smac-heuristic", 0.007, 42.6},
      {"combat/corridor", "focus-fire", 0.000, 45.0},
      {"combat/so_many_baneling", "random", 0.077, 22.3},
      {"combat/so_many_baneling", "smac-heuristic", 0.000, 13.5},
      {"combat/so_many_baneling", "focus-fire", 0.000, 13.0},
      {"combat/2c_vs_64zg", "random", 0.000, 27.6},
      {"combat/2c_vs_64zg", "smac-heuristic", 0.000, 24.4},
      {"combat/2c_vs_64zg", "focus-fire", 0.000, 24.6},
      {"combat/bane_vs_bane", "random", 0.647, 25.1},
      {"combat/bane_vs_bane", "smac-heuristic", 0.307, 12.4},
      {"combat/bane_vs_bane", "focus-fire", 0.307, 13.1},
      {"combat/2m_vs_1z", "random", 0.000, 36.7},
      {"combat/2m_vs_1z", "smac-heuristic", 0.000, 20.0},
      {"combat/2m_vs_1z", "focus-fire", 0.000, 20.0},
      {"combat/protoss_5_vs_5", "random", 0.000, 51.4},
      {"combat/protoss_5_vs_5", "smac-heuristic", 0.330, 59.3},
      {"combat/protoss_5_vs_5", "focus-fire", 0.495, 60.4},
      {"combat/protoss_10_vs_10", "random", 0.000, 55.4},
      {"combat/protoss_10_vs_10", "smac-heuristic", 0.277, 69.4},
      {"combat/protoss_10_vs_10", "focus-fire", 0.510, 71.1},
      {"combat/protoss_10_vs_11", "random", 0.000, 51.3},
      {"combat/protoss_10_vs_11", "smac-heuristic", 0.083, 58.8},
      {"combat/protoss_10_vs_11", "focus-fire", 0.122, 63.0},
      {"combat/protoss_20_vs_20", "random", 0.000, 57.6},
      {"combat/protoss_20_vs_20", "smac-heuristic", 0.260, 77.6},
      {"combat/protoss_20_vs_20", "focus-fire", 0.450, 81.7},
      {"combat/protoss_20_vs_23", "random", 0.000, 51.3},
      {"combat/protoss_20_vs_23", "smac-heuristic", 0.003, 55.7},
      {"combat/protoss_20_vs_23", "focus-fire", 0.015, 60.2},
      {"combat/terran_5_vs_5", "random", 0.000, 35.3},
      {"combat/terran_5_vs_5", "smac-heuristic", 0.205, 41.0},
      {"combat/terran_5_vs_5", "focus-fire", 0.258, 45.2},
      {"combat/terran_10_vs_10", "random", 0.000, 39.2},
      {"combat/terran_10_vs_10", "smac-heuristic", 0.160, 44.3},
      {"combat/terran_10_vs_10", "focus-fire", 0.205, 48.6},
      {"combat/terran_10_vs_11", "random", 0.000, 36.1},
      {"combat/terran_10_vs_11", "smac-heuristic", 0.055, 39.2},
      {"combat/terran_10_vs_11", "focus-fire", 0.040, 42.4},
      {"combat/terran_20_vs_20", "random", 0.000, 42.1},
      {"combat/terran_20_vs_20", "smac-heuristic", 0.115, 48.6},
      {"combat/terran_20_vs_20", "focus-fire", 0.083, 51.6},
      {"combat/terran_20_vs_23", "random", 0.000, 38.0},
      {"combat/terran_20_vs_23", "smac-heuristic", 0.000, 39.4},
      {"combat/terran_20_vs_23", "focus-fire", 0.005, 39.9},
      {"combat/zerg_5_vs_5", "random", 0.005, 27.4},
      {"combat/zerg_5_vs_5", "smac-heuristic", 0.200, 21.8},
      {"combat/zerg_5_vs_5", "focus-fire", 0.223, 22.4},
      {"combat/zerg_10_vs_10", "random", 0.000, 28.8},
      {"combat/zerg_10_vs_10", "smac-heuristic", 0.128, 24.3},
      {"combat/zerg_10_vs_10", "focus-fire", 0.165, 24.9},
      {"combat/zerg_10_vs_11", "random", 0.003, 27.7},
      {"combat/zerg_10_vs_11", "smac-heuristic", 0.045, 22.1},
      {"combat/zerg_10_vs_11", "focus-fire", 0.107, 23.3},
      {"combat/zerg_20_vs_20", "random", 0.000, 31.1},
      {"combat/zerg_20_vs_20", "smac-heuristic", 0.092, 26.5},
      {"combat/zerg_20_vs_20", "focus-fire", 0.110, 27.3},
      {"combat/zerg_20_vs_23", "random", 0.000, 28.8},
      {"combat/zerg_20_vs_23", "smac-heuristic", 0.030, 22.9},
      {"combat/zerg_20_vs_23", "focus-fire", 0.048, 24.1},
};

class BehaviourTest : public ::testing::TestWithParam<Pinned> {};

TEST_P(BehaviourTest, WinRateAndLengthStayNearTheirMeasurement) {
  const Pinned& p = GetParam();
  constexpr int kEpisodes = 100;
  auto r = PlayScriptedEpisodes(p.scenario, EnvironmentOptions(), p.policy, kEpisodes, 1);
  ASSERT_TRUE(r.ok()) << r.status();
  const double sd = std::sqrt(p.win_rate * (1 - p.win_rate) / kEpisodes);
  const double win_margin = 4 * sd + 0.05;
  EXPECT_GE(r->win_rate, p.win_rate - win_margin) << p.scenario << " " << p.policy;
  EXPECT_LE(r->win_rate, p.win_rate + win_margin) << p.scenario << " " << p.policy;
  const double length_margin = 0.25 * p.mean_length + 1;
  EXPECT_GE(r->mean_length, p.mean_length - length_margin) << p.scenario << " " << p.policy;
  EXPECT_LE(r->mean_length, p.mean_length + length_margin) << p.scenario << " " << p.policy;
}

std::string Name(const ::testing::TestParamInfo<Pinned>& info) {
  std::string name = std::string(info.param.scenario).substr(7) + "_" + info.param.policy;
  for (char& c : name) {
    if (c == '-') c = '_';
  }
  return name;
}

INSTANTIATE_TEST_SUITE_P(EveryMap, BehaviourTest, ::testing::ValuesIn(kPinned), Name);

}  // namespace
}  // namespace cadp::combat
