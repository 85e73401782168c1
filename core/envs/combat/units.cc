#include "core/envs/combat/units.h"

#include <algorithm>
#include <array>
#include <string>

#include "absl/strings/str_cat.h"

namespace cadp::combat {
namespace {

// Stock StarCraft II (LotV) values at Normal speed; SMAC's map copies (UnitData.xml) set HP,
// shields, armor, radius, sight and speed. Scan ranges are the enemy AI's acquisition distance
// (edge to edge, like weapon range): the weapon range, at least 5 (SC2's minimum scan range); the
// spine crawler scans 10 (SMAClite's value).
std::array<UnitStats, kNumUnitTypes> MakeTable() {
  std::array<UnitStats, kNumUnitTypes> t{};
  auto at = [&](UnitType type) -> UnitStats& { return t[static_cast<int>(type)]; };
  // clang-format off
  //                              name             race           HP   shield armor attributes                         radius   sight speed   damage bonus bonus_attr hits range  cooldown max_cd ground air   scan
  at(UnitType::kMarine)       = {"marine",        Race::kTerran,  45,  0,     0, kLight | kBiological,                0.375f,  9,    2.25f,   6,     0,    0,         1,   5,     0.861f,  15,    true,  true,  5};
  at(UnitType::kMarauder)     = {"marauder",      Race::kTerran,  125, 0,     1, kArmored | kBiological,              0.5625f, 10,   2.25f,   10,    10,   kArmored,  1,   6,     1.5f,    25,    true,  false, 6};
  at(UnitType::kMedivac)      = {"medivac",       Race::kTerran,  150, 0,     1, kArmored | kMechanical,              0.75f,   11,   2.75f,   0,     0,    0,         0,   0,     0,       200,   false, false, 5};
  at(UnitType::kStalker)      = {"stalker",       Race::kProtoss, 80,  80,    1, kArmored | kMechanical,              0.625f,  10,   2.9531f, 13,    5,    kArmored,  1,   6,     1.87f,   35,    true,  true,  6};
  at(UnitType::kZealot)       = {"zealot",        Race::kProtoss, 100, 50,    1, kLight | kBiological,                0.5f,    9,    2.25f,   8,     0,    0,         2,   0.1f,  1.2f,    22,    true,  false, 5};
  at(UnitType::kColossus)     = {"colossus",      Race::kProtoss, 200, 150,   1, kArmored | kMechanical | kMassive,   1.0f,    10,   2.25f,   10,    5,    kLight,    2,   7,     1.5f,    24,    true,  false, 7};
  at(UnitType::kHydralisk)    = {"hydralisk",     Race::kZerg,    80,  0,     0, kLight | kBiological,                0.625f,  9,    2.25f,   12,    0,    0,         1,   5,     0.83f,   10,    true,  true,  5};
  at(UnitType::kZergling)     = {"zergling",      Race::kZerg,    35,  0,     0, kLight | kBiological,                0.375f,  8,    2.9531f, 5,     0,    0,         1,   0.1f,  0.696f,  11,    true,  false, 5};
  at(UnitType::kBaneling)     = {"baneling",      Race::kZerg,    30,  0,     0, kBiological,                         0.375f,  8,    2.5f,    16,    19,   kLight,    1,   0.25f, 0.833f,  1,     true,  false, 5};
  at(UnitType::kSpineCrawler) = {"spine_crawler", Race::kZerg,    300, 0,     2, kArmored | kBiological | kStructure, 1.0f,    11,   0,       25,    5,    kArmored,  1,   7,     1.85f,   26,    true,  false, 10};
  // clang-format on
  UnitStats& medivac = at(UnitType::kMedivac);
  medivac.air = true;
  medivac.healer = true;
  medivac.heal_rate = 9.0f;
  medivac.heal_range = 4.0f;
  medivac.energy_start = 50;
  medivac.energy_max = 200;
  medivac.energy_regen = 0.5625f;
  medivac.hp_per_energy = 3.0f;
  at(UnitType::kColossus).cliff_walker = true;
  at(UnitType::kColossus).line_splash = true;
  at(UnitType::kBaneling).suicide = true;
  at(UnitType::kBaneling).splash_radius = 2.2f;
  return t;
}

const std::array<UnitStats, kNumUnitTypes>& Table() {
  static const std::array<UnitStats, kNumUnitTypes> table = MakeTable();
  return table;
}

}  // namespace

const UnitStats& Stats(UnitType type) { return Table()[static_cast<int>(type)]; }

absl::StatusOr<UnitType> UnitTypeFromName(absl::string_view name) {
  for (int i = 0; i < kNumUnitTypes; ++i) {
    if (name == Table()[i].name) return static_cast<UnitType>(i);
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown unit type '", name, "'"));
}

float SmacV2ShootRange(UnitType type) {
  const UnitStats& s = Stats(type);
  return std::max(s.healer ? s.heal_range : s.range, 2.0f);
}

}  // namespace cadp::combat
