// The combat environment: observations, state, masks and frames. Declared in combat_env.h; the
// shared constants and helpers are in combat_internal.h.
#include "core/envs/combat/combat_env.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/envs/combat/combat_internal.h"
#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp::combat {

void CombatEnv::WriteAvailActions(absl::Span<uint8_t> out) const {
  const int n_actions = spec_.n_actions;
  CADP_CHECK(static_cast<int>(out.size()) == n_agents_ * n_actions);
  for (int i = 0; i < n_agents_; ++i) {
    uint8_t* row = out.data() + i * n_actions;
    const Unit& u = units_[i];
    std::fill(row, row + n_actions, uint8_t{0});
    if (!u.alive) {
      row[kNoOp] = 1;
      continue;
    }
    row[kStop] = 1;
    for (int a = kMoveNorth; a <= kMoveWest; ++a) row[a] = MoveAvailable(u, a);
    for (int a = kFirstTargetAction; a < n_actions; ++a) {
      row[a] = TargetAvailable(i, a - kFirstTargetAction);
    }
  }
}

void CombatEnv::WriteObservations(absl::Span<float> out) const {
  const int obs_size = spec_.obs_size;
  const int n_actions = spec_.n_actions;
  CADP_CHECK(static_cast<int>(out.size()) == n_agents_ * obs_size);
  std::fill(out.begin(), out.end(), 0.0f);
  const int ally_base = move_feat_ + n_enemies_ * enemy_feat_;
  const int own_base = ally_base + (n_agents_ - 1) * ally_feat_;
  for (int i = 0; i < n_agents_; ++i) {
    const Unit& u = units_[i];
    if (!u.alive) continue;
    float* row = out.data() + i * obs_size;
    for (int a = kMoveNorth; a <= kMoveWest; ++a) row[a - kMoveNorth] = MoveAvailable(u, a);
    if (options_.obs_pathing_grid) {
      // SMAC's get_surrounding_pathing: the cells 2 * move_amount (4) away along the axes and
      // move_amount (2) away on the diagonals of the unit's cell; 1 off the map.
      const int cx = static_cast<int>(u.x), cy = static_cast<int>(u.y);
      static constexpr int kOffsets[kPathingPoints][2] = {{0, 4},  {0, -4}, {4, 0},  {-4, 0},
                                                          {2, 2},  {-2, -2}, {2, -2}, {-2, 2}};
      for (int p = 0; p < kPathingPoints; ++p) {
        const int px = cx + kOffsets[p][0], py = cy + kOffsets[p][1];
        const bool inside = px >= 0 && py >= 0 && px < kMapSize && py < kMapSize;
        row[4 + p] = !inside || scenario_.ground.Pathable(px, py) ? 1.0f : 0.0f;
      }
    }
    const float sight = u.sight;
    const float inv_sight = sight > 0 ? 1.0f / sight : 0.0f;
    for (int k = 0; k < n_enemies_; ++k) {
      const Unit& e = units_[n_agents_ + k];
      if (!e.alive) continue;
      const float dx = e.x - u.x, dy = e.y - u.y;
      const float d = std::sqrt(dx * dx + dy * dy);
      if (!(d < sight)) continue;
      float* f = row + move_feat_ + k * enemy_feat_;
      // SMAC copies the mask bit of action 6 + k (for a medivac that is the heal of ally k).
      f[0] = kFirstTargetAction + k < n_actions ? TargetAvailable(i, k) : 0.0f;
      f[1] = d * inv_sight;
      f[2] = dx * inv_sight;
      f[3] = dy * inv_sight;
      int idx = 4;
      if (options_.obs_all_health) {
        f[idx++] = e.health / e.health_max;
        if (enemy_shield_) f[idx++] = e.shield_max > 0 ? e.shield / e.shield_max : 0.0f;
      }
      const int t = enemy_type_index_[static_cast<int>(e.type)];
      if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
    }
    int slot = 0;
    for (int j = 0; j < n_agents_; ++j) {
      if (j == i) continue;
      const Unit& a = units_[j];
      float* f = row + ally_base + slot * ally_feat_;
      ++slot;
      if (!a.alive) continue;
      const float dx = a.x - u.x, dy = a.y - u.y;
      const float d = std::sqrt(dx * dx + dy * dy);
      if (!(d < sight)) continue;
      f[0] = 1.0f;
      f[1] = d * inv_sight;
      f[2] = dx * inv_sight;
      f[3] = dy * inv_sight;
      int idx = 4;
      if (options_.obs_all_health) {
        f[idx++] = a.health / a.health_max;
        if (ally_shield_) f[idx++] = a.shield_max > 0 ? a.shield / a.shield_max : 0.0f;
      }
      const int t = ally_type_index_[static_cast<int>(a.type)];
      if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
      idx += type_bits_;
      if (options_.obs_last_action && last_actions_[j] >= 0) f[idx + last_actions_[j]] = 1.0f;
    }
    float* f = row + own_base;
    int idx = 0;
    if (options_.obs_own_health) {
      f[idx++] = u.health / u.health_max;
      if (ally_shield_) f[idx++] = u.shield_max > 0 ? u.shield / u.shield_max : 0.0f;
    }
    if (options_.obs_own_pos) {
      f[idx++] = u.x / kMapSize;
      f[idx++] = u.y / kMapSize;
    }
    const int t = ally_type_index_[static_cast<int>(u.type)];
    if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
    idx += type_bits_;
    if (options_.obs_timestep_number) {
      f[idx++] = static_cast<float>(episode_step()) / spec_.episode_limit;
    }
  }
}

void CombatEnv::WriteState(absl::Span<float> out) const {
  CADP_CHECK(static_cast<int>(out.size()) == spec_.state_size);
  if (options_.obs_instead_of_state) {
    WriteObservations(out);  // SMAC's obs_instead_of_state: the observations, agent by agent
    return;
  }
  std::fill(out.begin(), out.end(), 0.0f);
  const float half = kMapSize / 2.0f;
  for (int i = 0; i < n_agents_; ++i) {
    const Unit& u = units_[i];
    if (!u.alive) continue;
    float* f = out.data() + i * ally_state_;
    f[0] = u.health / u.health_max;
    // Medivacs report energy over SMAC's constant 200; others the cooldown in game loops over
    // SMAC's per-type constant (which can exceed 1, as in SMAC).
    f[1] = u.stats->healer ? u.energy / u.stats->max_cooldown_loops
                           : u.cooldown * kTicksPerSecond / u.stats->max_cooldown_loops;
    f[2] = (u.x - half) / kMapSize;
    f[3] = (u.y - half) / kMapSize;
    int idx = 4;
    if (ally_shield_) f[idx++] = u.shield_max > 0 ? u.shield / u.shield_max : 0.0f;
    const int t = ally_type_index_[static_cast<int>(u.type)];
    if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
  }
  const int enemy_base = n_agents_ * ally_state_;
  for (int k = 0; k < n_enemies_; ++k) {
    const Unit& e = units_[n_agents_ + k];
    if (!e.alive) continue;
    float* f = out.data() + enemy_base + k * enemy_state_;
    f[0] = e.health / e.health_max;
    f[1] = (e.x - half) / kMapSize;
    f[2] = (e.y - half) / kMapSize;
    int idx = 3;
    if (enemy_shield_) f[idx++] = e.shield_max > 0 ? e.shield / e.shield_max : 0.0f;
    const int t = enemy_type_index_[static_cast<int>(e.type)];
    if (type_bits_ > 0 && t >= 0) f[idx + t] = 1.0f;
  }
  int base = enemy_base + n_enemies_ * enemy_state_;
  if (options_.state_last_action) {
    for (int i = 0; i < n_agents_; ++i) {
      if (last_actions_[i] >= 0) out[base + i * spec_.n_actions + last_actions_[i]] = 1.0f;
    }
    base += n_agents_ * spec_.n_actions;
  }
  if (options_.state_timestep_number) {
    out[base] = static_cast<float>(episode_step()) / spec_.episode_limit;
  }
}

std::optional<Frame> CombatEnv::CurrentFrame() const {
  Frame frame;
  frame.episode_step = episode_step();
  frame.map_width = frame.map_height = kMapSize;
  frame.units.reserve(n_units_);
  for (const Unit& u : units_) {
    UnitFrame f;
    f.team = u.ally ? 0 : 1;
    f.unit_type = u.stats->name;
    f.x = u.x;
    f.y = u.y;
    f.health = u.health;
    f.health_max = u.health_max;
    f.shield = u.shield;
    f.shield_max = u.shield_max;
    f.alive = u.alive;
    f.target = u.alive ? u.target : -1;
    frame.units.push_back(std::move(f));
  }
  return frame;
}

}  // namespace cadp::combat
