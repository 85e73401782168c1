#include "core/envs/combat/scenarios.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "absl/strings/str_cat.h"

namespace cadp::combat {

void PathingGrid::Set(int x0, int x1, int y0, int y1, bool value) {
  for (int y = std::max(y0, 0); y < std::min(y1, kMapSize); ++y) {
    for (int x = std::max(x0, 0); x < std::min(x1, kMapSize); ++x) {
      cells[y * kMapSize + x] = value ? 1 : 0;
    }
  }
}

int CombatScenario::NumAllies() const {
  if (generated) return n_units;
  int n = 0;
  for (const SpawnGroup& g : groups) n += g.ally ? g.count : 0;
  return n;
}

int CombatScenario::NumEnemies() const {
  if (generated) return n_enemies;
  int n = 0;
  for (const SpawnGroup& g : groups) n += g.ally ? 0 : g.count;
  return n;
}

namespace {

using U = UnitType;

// Pathable areas, at the 2-cell resolution of the decoded t3CellFlags (section 2.1).
PathingGrid Band(int y0, int y1) {
  PathingGrid g;
  g.Set(0, kMapSize, y0, y1, true);
  return g;
}

PathingGrid WholeMap() { return Band(0, kMapSize); }

PathingGrid Arena6h() {  // 6h_vs_8z: x in [8,22), y in [8,20), corners cut
  PathingGrid g;
  g.Set(8, 22, 10, 18, true);
  g.Set(10, 20, 8, 10, true);
  g.Set(10, 20, 18, 20, true);
  return g;
}

PathingGrid Pentagon() {  // 2s_vs_1sc
  PathingGrid g;
  g.Set(8, 20, 8, 20, true);
  g.Set(10, 18, 20, 22, true);
  g.Set(12, 16, 22, 24, true);
  return g;
}

PathingGrid Octagon() {  // bane_vs_bane, 2m_vs_1z
  PathingGrid g;
  for (int y = 6; y < 26; ++y) {
    for (int x = 6; x < 26; ++x) {
      if (std::fabs(x + 0.5f - 16) + std::fabs(y + 0.5f - 16) <= 15.0f)
        g.Set(x, x + 1, y, y + 1, true);
    }
  }
  return g;
}

// corridor: a south-west room, a 2-cell choke and a diagonal corridor widening to the north-east.
// The room, the choke and the corridor's first rows overlap by one cell so that ground units can
// walk from one to the next (the 2-cell survey only touches them at corners).
PathingGrid Corridor() {
  PathingGrid g;
  g.Set(2, 12, 2, 12, true);    // room
  g.Set(11, 14, 11, 14, true);  // choke
  g.Set(13, 26, 14, 16, true);
  g.Set(12, 28, 16, 18, true);
  g.Set(12, 30, 18, 22, true);
  g.Set(14, 30, 22, 24, true);
  g.Set(16, 30, 24, 26, true);
  g.Set(18, 30, 26, 28, true);
  g.Set(20, 30, 28, 30, true);
  g.convex = false;
  return g;
}

PathingGrid ManyBanelingBand() {  // so_many_baneling: a diagonal band south-west to north-east
  PathingGrid g;
  for (int y = 2; y < 30; y += 2) {
    const int lo = static_cast<int>(2 + (y - 2) * 0.8f);
    const int hi = std::min(30, y + 6);
    g.Set(lo, hi, y, y + 2, true);
  }
  g.convex = false;
  return g;
}

PathingGrid Ravine(bool cliff_walker) {  // 2c_vs_64zg: a band with an unpathable ridge
  PathingGrid g = Band(6, 20);
  if (!cliff_walker) {
    g.Set(4, 28, 12, 14, false);
    g.convex = false;
  }
  return g;
}

struct MapTypeTables {
  std::vector<UnitType> ally, enemy;
};

MapTypeTables Marines() { return {}; }
MapTypeTables Mmm() {
  return {{U::kMarauder, U::kMarine, U::kMedivac}, {U::kMarauder, U::kMarine, U::kMedivac}};
}
MapTypeTables StalkersAndZealots() {
  return {{U::kStalker, U::kZealot}, {U::kZealot, U::kStalker}};
}
MapTypeTables ColossiStalkersZealots() {
  return {{U::kColossus, U::kStalker, U::kZealot}, {U::kColossus, U::kStalker, U::kZealot}};
}
MapTypeTables Bane() { return {{U::kBaneling, U::kZergling}, {U::kBaneling, U::kZergling}}; }

CombatScenario V1(std::string name, int limit, Race ally_race, Race enemy_race, MapTypeTables types,
                  std::vector<SpawnGroup> groups, PathingGrid ground) {
  CombatScenario s;
  s.name = std::move(name);
  s.episode_limit = limit;
  s.ally_race = ally_race;
  s.enemy_race = enemy_race;
  s.ally_type_order = std::move(types.ally);
  s.enemy_type_order = std::move(types.enemy);
  s.groups = std::move(groups);
  s.cliff = ground;
  s.ground = std::move(ground);
  return s;
}

// The standard layout: allies around (9, 16), enemies around (23, 16), enemies attack-move to
// (9, 16), the band y in [8, 24).
CombatScenario Standard(std::string name, int limit, Race race, MapTypeTables types,
                        std::vector<std::pair<U, int>> allies,
                        std::vector<std::pair<U, int>> enemies) {
  std::vector<SpawnGroup> groups;
  for (auto [t, n] : allies) groups.push_back({true, t, n, 9, 16});
  for (auto [t, n] : enemies) groups.push_back({false, t, n, 23, 16});
  return V1(std::move(name), limit, race, race, std::move(types), std::move(groups), Band(8, 24));
}

std::string Describe(const CombatScenario& s) {
  auto team = [&](bool ally) {
    std::vector<std::pair<UnitType, int>> counts;  // in spawn order, one entry per type
    for (const SpawnGroup& g : s.groups) {
      if (g.ally != ally) continue;
      auto it = std::find_if(counts.begin(), counts.end(),
                             [&](const auto& c) { return c.first == g.type; });
      if (it == counts.end()) {
        counts.push_back({g.type, g.count});
      } else {
        it->second += g.count;
      }
    }
    std::string out;
    for (const auto& [type, n] : counts) {
      absl::StrAppend(&out, out.empty() ? "" : " + ", n, " ", Stats(type).name);
    }
    return out;
  };
  return absl::StrCat("SMAC map ", s.name, ": ", team(true), " vs ", team(false),
                      ", episode_limit ", s.episode_limit);
}

std::vector<CombatScenario> MakeScenarios() {
  std::vector<CombatScenario> out;
  const Race T = Race::kTerran, P = Race::kProtoss, Z = Race::kZerg;
  auto marines = [&](std::string name, int a, int e, int limit) {
    out.push_back(
        Standard(std::move(name), limit, T, Marines(), {{U::kMarine, a}}, {{U::kMarine, e}}));
  };
  marines("3m", 3, 3, 60);
  marines("8m", 8, 8, 120);
  marines("25m", 25, 25, 150);
  marines("5m_vs_6m", 5, 6, 70);
  marines("8m_vs_9m", 8, 9, 120);
  marines("10m_vs_11m", 10, 11, 150);
  marines("27m_vs_30m", 27, 30, 180);
  out.push_back(Standard("MMM", 150, T, Mmm(),
                         {{U::kMarauder, 2}, {U::kMarine, 7}, {U::kMedivac, 1}},
                         {{U::kMarauder, 2}, {U::kMarine, 7}, {U::kMedivac, 1}}));
  out.back().medivac_rule = true;
  out.push_back(Standard("MMM2", 180, T, Mmm(),
                         {{U::kMarauder, 2}, {U::kMarine, 7}, {U::kMedivac, 1}},
                         {{U::kMarauder, 3}, {U::kMarine, 8}, {U::kMedivac, 1}}));
  out.back().medivac_rule = true;
  auto sz = [&](std::string name, int limit, int s_a, int z_a, int s_e, int z_e) {
    out.push_back(Standard(std::move(name), limit, P, StalkersAndZealots(),
                           {{U::kStalker, s_a}, {U::kZealot, z_a}},
                           {{U::kStalker, s_e}, {U::kZealot, z_e}}));
  };
  sz("2s3z", 120, 2, 3, 2, 3);
  sz("3s5z", 150, 3, 5, 3, 5);
  sz("3s5z_vs_3s6z", 170, 3, 5, 3, 6);
  out.push_back(Standard("1c3s5z", 180, P, ColossiStalkersZealots(),
                         {{U::kColossus, 1}, {U::kStalker, 3}, {U::kZealot, 5}},
                         {{U::kColossus, 1}, {U::kStalker, 3}, {U::kZealot, 5}}));
  for (auto [name, z, limit] : std::vector<std::tuple<std::string, int, int>>{
           {"3s_vs_3z", 3, 150}, {"3s_vs_4z", 4, 200}, {"3s_vs_5z", 5, 250}}) {
    out.push_back(V1(name, limit, P, P, Marines(),
                     {{true, U::kStalker, 3, 9, 16}, {false, U::kZealot, z, 23, 16}}, WholeMap()));
  }
  {
    CombatScenario s =
        V1("6h_vs_8z", 150, Z, P, Marines(),
           {{true, U::kHydralisk, 6, 14.60f, 9.49f}, {false, U::kZealot, 8, 14.41f, 16.76f}},
           Arena6h());
    s.attack_x = 14.60f;
    s.attack_y = 9.49f;
    out.push_back(std::move(s));
  }
  {
    CombatScenario s = V1("2s_vs_1sc", 300, P, Z, Marines(),
                          {{true, U::kStalker, 1, 11.12f, 10.34f},
                           {true, U::kStalker, 1, 16.98f, 10.37f},
                           {false, U::kSpineCrawler, 1, 13.92f, 20.04f}},
                          Pentagon());
    s.enemy_order = EnemyOrder::kNone;
    out.push_back(std::move(s));
  }
  {
    CombatScenario s =
        V1("corridor", 400, P, Z, Marines(),
           {{true, U::kZealot, 6, 19.04f, 19.12f}, {false, U::kZergling, 24, 27.91f, 28.24f}},
           Corridor());
    s.attack_x = 4.47f;
    s.attack_y = 4.33f;
    out.push_back(std::move(s));
  }
  {
    CombatScenario s =
        V1("so_many_baneling", 100, P, Z, Marines(),
           {{true, U::kZealot, 7, 11.47f, 12.02f}, {false, U::kBaneling, 32, 27.91f, 28.24f}},
           ManyBanelingBand());
    s.attack_x = 4.47f;
    s.attack_y = 4.33f;
    out.push_back(std::move(s));
  }
  {
    CombatScenario s =
        V1("2c_vs_64zg", 400, P, Z, Marines(),
           {{true, U::kColossus, 2, 16, 16}, {false, U::kZergling, 64, 16, 9}}, Ravine(false));
    s.cliff = Ravine(true);
    s.enemy_order = EnemyOrder::kAttackAllies;
    out.push_back(std::move(s));
  }
  {
    CombatScenario s = V1("bane_vs_bane", 200, Z, Z, Bane(),
                          {{true, U::kZergling, 20, 16, 11},
                           {true, U::kBaneling, 4, 16, 8},
                           {false, U::kZergling, 20, 16, 21},
                           {false, U::kBaneling, 4, 16, 24}},
                          Octagon());
    s.attack_x = 16;
    s.attack_y = 8;
    out.push_back(std::move(s));
  }
  {
    CombatScenario s = V1("2m_vs_1z", 150, T, P, Marines(),
                          {{true, U::kMarine, 1, 13, 12},
                           {true, U::kMarine, 1, 19, 12},
                           {false, U::kZealot, 1, 16, 19}},
                          Octagon());
    s.enemy_order = EnemyOrder::kAttackMoveRandomBetween;
    s.attack_x = 13;
    s.attack_y = 12;
    s.attack2_x = 19;
    s.attack2_y = 12;
    out.push_back(std::move(s));
  }
  for (CombatScenario& s : out) s.description = Describe(s);

  // SMACv2-style generated scenarios on the flat 32 x 32 map (section 2.4).
  struct RaceDef {
    const char* name;
    Race race;
    std::vector<UnitType> types;
    std::vector<UnitType> exceptions;
  };
  const std::vector<RaceDef> races = {
      {"protoss", P, {U::kStalker, U::kZealot, U::kColossus}, {}},
      {"terran", T, {U::kMarine, U::kMarauder, U::kMedivac}, {U::kMedivac}},
      {"zerg", Z, {U::kZergling, U::kHydralisk, U::kBaneling}, {U::kBaneling}},
  };
  const std::vector<std::pair<int, int>> sizes = {{5, 5}, {10, 10}, {10, 11}, {20, 20}, {20, 23}};
  for (const RaceDef& r : races) {
    for (auto [a, e] : sizes) {
      CombatScenario s;
      s.name = absl::StrCat(r.name, "_", a, "_vs_", e);
      s.episode_limit = 200;
      s.ally_race = s.enemy_race = r.race;
      s.ally_type_order = s.enemy_type_order = r.types;
      s.medivac_rule = r.race == T;
      s.enemy_order = EnemyOrder::kSmacV2;
      s.ground = s.cliff = WholeMap();
      s.generated = true;
      s.n_units = a;
      s.n_enemies = e;
      s.gen_types = r.types;
      s.gen_weights = {0.45, 0.45, 0.10};
      s.gen_exceptions = r.exceptions;
      s.description = absl::StrCat("SMACv2-style ", r.name, " battle: ", a, " vs ", e,
                                   " units drawn (", Stats(r.types[0]).name, " 0.45, ",
                                   Stats(r.types[1]).name, " 0.45, ", Stats(r.types[2]).name,
                                   " 0.10), surrounded or reflected starts, episode_limit 200");
      out.push_back(std::move(s));
    }
  }
  return out;
}

}  // namespace

const std::vector<CombatScenario>& CombatScenarios() {
  static const std::vector<CombatScenario>* scenarios =
      new std::vector<CombatScenario>(MakeScenarios());
  return *scenarios;
}

absl::StatusOr<const CombatScenario*> FindCombatScenario(absl::string_view name) {
  for (const CombatScenario& s : CombatScenarios()) {
    if (s.name == name) return &s;
  }
  return absl::NotFoundError(absl::StrCat("unknown combat scenario '", name, "'"));
}

}  // namespace cadp::combat
