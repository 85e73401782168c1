// CombatEnv: a SMAC-compatible StarCraft II micromanagement simulator (scenarios "combat/<map>").
//
// One CombatEnv runs one CombatScenario (scenarios.h) with SMAC's rules and layouts:
//   * time: 16 ticks per game-second, 8 ticks per step, Normal-speed unit statistics (units.h);
//   * combat: shields absorb first, then armor per hit, then HP; attribute bonuses; multi-hit
//     attacks; weapon range edge to edge; attack orders chase their target; cooldowns with SC2's
//     random delay; shield regeneration after 10 s; zerg regeneration; medivac heals with energy;
//     baneling explosions; colossus line splash; both sides act on the same tick's state (shots
//     land, then moves); separation in which friends push friends and enemies block; pathable
//     cells per map (units walk around walls by a breadth-first flow field);
//   * enemy AI: SMAC's attack-move with SC2's unit logic (acquire edge to edge, attackers first;
//     answer an attack on itself or on a friend in sight; chase while the target stays near or
//     keeps fighting; otherwise walk to the map's attack point and idle there), or, for generated
//     scenarios, SMACv2's (every step each idle enemy attacks the ally closest to it);
//   * observations, state, available actions and reward in SMAC v1's layout and normalisation
//     (SMACv2's for generated scenarios); feature names in spec().
// Allies are the agents 0..n_agents-1 (SMAC's order: by unit type, then x, then y); enemies follow.
//
// Thread-safety: as Environment (external synchronization required). The hot path (Step and the
// Write* methods) does not allocate.
//
// Example:
//   ASSIGN_OR_RETURN(auto env, MakeEnvironment("combat/3m", EnvironmentOptions(), /*seed=*/1));
//   env->Reset();
//   ASSIGN_OR_RETURN(StepResult r, env->Step({6, 6, 6}));  // all three attack enemy 0
#ifndef CADP_CORE_ENVS_COMBAT_COMBAT_ENV_H_
#define CADP_CORE_ENVS_COMBAT_COMBAT_ENV_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/envs/combat/scenarios.h"
#include "core/envs/combat/units.h"
#include "core/envs/environment.h"
#include "core/envs/registry.h"

namespace cadp::combat {

// SMAC action indices.
inline constexpr int kNoOp = 0;
inline constexpr int kStop = 1;
inline constexpr int kMoveNorth = 2;          // +y
inline constexpr int kMoveSouth = 3;          // -y
inline constexpr int kMoveEast = 4;           // +x
inline constexpr int kMoveWest = 5;           // -x
inline constexpr int kFirstTargetAction = 6;  // attack enemy k (medivac: heal ally k) = 6 + k

// Options of every combat scenario (the scenario options of the registry, parsed). Defaults are
// SMAC's (PyMARL's sc2.yaml) for v1 maps and SMACv2's for generated scenarios.
struct CombatOptions {
  // Observation and action-mask ranges (centre distances). Unset: 9 and 6 for SMAC v1 maps;
  // per-unit ranges (SMACv2's use_unit_ranges) for generated scenarios. Sight 0 hides every
  // other unit.
  std::optional<float> sight_range;
  std::optional<float> shoot_range;
  int episode_limit = 0;  // 0: the scenario's
  bool obs_last_action = false;
  bool obs_own_pos = false;  // generated scenarios: true
  bool obs_timestep_number = false;
  bool obs_all_health = true;    // others' health and shield in the observation
  bool obs_own_health = true;    // own health and shield
  bool obs_pathing_grid = false;  // 8 surrounding pathing values (SMAC's n_obs_pathing)
  bool obs_instead_of_state = false;  // the state is the joined observations
  bool state_last_action = true;
  bool state_timestep_number = false;
  bool reward_sparse = false;
  bool reward_only_positive = true;
  bool reward_scale = true;
  float reward_scale_rate = 20;
  float reward_death_value = 10;
  float reward_win = 200;
  float reward_defeat = 0;
  float reward_negative_scale = 0.5f;
  bool continuing_episode = false;
  // Generated scenarios only.
  int n_units = 0;    // 0: the scenario's
  int n_enemies = 0;  // 0: the scenario's
  StartPositions start_positions = StartPositions::kSurroundedAndReflect;
};

// The options every combat scenario accepts (name, default, description), for ScenarioInfo.
std::vector<OptionInfo> CombatOptionInfos(const CombatScenario& scenario);

// Parses registry options for `scenario`; INVALID_ARGUMENT naming the option and the accepted
// values for a bad one.
absl::StatusOr<CombatOptions> ParseCombatOptions(const CombatScenario& scenario,
                                                 const EnvironmentOptions& options);

// A unit of the battle, as the simulator holds it (read-only to scripts; tests may edit it through
// mutable_units() to build situations).
struct Unit {
  UnitType type = UnitType::kMarine;
  const UnitStats* stats = nullptr;
  bool ally = true;
  bool alive = true;
  float x = 0, y = 0;
  float health = 0, shield = 0, energy = 0;
  float health_max = 0, shield_max = 0;
  float cooldown = 0;          // game-seconds until the weapon can fire again
  float since_damage = 1e9f;   // game-seconds since the unit last took damage
  float sight = 9, shoot = 6;  // observation and mask ranges (centre distance)
  // Current order. target: a unit index (attack or heal), -1 for none; moving toward (move_x,
  // move_y) when has_move.
  int target = -1;
  bool has_move = false;
  float move_x = 0, move_y = 0;
  bool forced_target = false;  // enemy: an attack order on a unit (chase until it dies)
  // Has fired at its current target: keeps firing while the target is within weapon range plus
  // SC2's range slop, without stepping closer.
  bool engaged = false;
  int last_attacker = -1;  // the unit that hit it last (since_damage ago); the AI answers it
  // Separation: stood attacking (a target in range) this tick, and moved since the last pass.
  bool holding = false;
  bool moved = false;
  // Reward bookkeeping: health + shield at the start of the step, and whether its death was paid.
  float prev_health = 0, prev_shield = 0;
  bool death_counted = false;
  // Movement cache: whether the straight line from cell los_from to cell los_to is walkable.
  int los_from = -1, los_to = -1;
  bool los_clear = false;
};

class CombatEnv final : public Environment {
 public:
  // Creates the environment; the scenario must outlive it (registered scenarios are static).
  CombatEnv(const CombatScenario& scenario, const CombatOptions& options, uint64_t seed);

  const EnvironmentSpec& spec() const override { return spec_; }
  void WriteObservations(absl::Span<float> out) const override;
  void WriteState(absl::Span<float> out) const override;
  void WriteAvailActions(absl::Span<uint8_t> out) const override;
  std::optional<Frame> CurrentFrame() const override;

  const CombatScenario& scenario() const { return scenario_; }
  const CombatOptions& options() const { return options_; }
  int n_agents() const { return n_agents_; }
  int n_enemies() const { return n_enemies_; }
  // Units: allies (agents) 0..n_agents-1, then enemies; enemy k is units()[n_agents + k].
  absl::Span<const Unit> units() const { return units_; }
  // For tests that build situations (positions, health, ...). Changing the number of units is
  // not allowed.
  absl::Span<Unit> mutable_units() { return absl::MakeSpan(units_); }
  // SMAC's reward normaliser: 10 n_enemies + 200 + sum of enemy HP and shields (for generated
  // scenarios, of a team drawn from the creation seed; fixed for the environment's life).
  float max_reward() const { return max_reward_; }
  // Whether unit `index` could stand at (x, y) (its pathing grid, or the map for air units).
  bool PathableFor(int index, float x, float y) const;
  // Advances the simulation by one tick without agent actions (tests of timing and regeneration).
  void TickForTest() { Tick(); }

  // A unit's collision body, as separation works on it (implementation detail).
  struct Body {
    float x, y, r;
    uint8_t layer;  // 0 ground, 1 cliff walkers (colossi: small units walk under them), 2 air
    bool movable;
    bool ally;     // the side: only friends push each other, enemies block
    bool holding;  // attacking: holds its ground against pushing friends
    bool moved;    // moved since the last pass: the one of two enemies that walked in yields
    int16_t index;
    const PathingGrid* grid;  // nullptr: anywhere on the map
  };

 protected:
  void DoReset() override;
  StepResult DoStep(absl::Span<const int32_t> actions) override;
  bool IsActionAvailable(int agent, int action) const override;

 private:
  struct FlowField {
    int grid = -1;  // 0 ground, 1 cliff
    int goal = -1;  // goal cell index
    uint64_t last_used = 0;
    std::array<uint16_t, kMapSize * kMapSize> dist{};
  };

  void BuildSpec();
  void SpawnFixed();
  void SpawnGenerated();
  void PlaceGroup(int first, int count, float cx, float cy);
  void SortAllies();
  void ResolveOverlaps(int passes);
  void Tick();
  void EnemyAi(int index);
  void HealerAi(int index);
  int NearestTarget(int index, float max_edge_distance, bool healers_only = false) const;
  int AttackerToAnswer(int index) const;
  void SetTarget(Unit& u, int target);
  // What a unit does this tick, decided from the state at the tick's start (both sides alike).
  struct Intent {
    enum Kind : uint8_t { kNone, kFire, kHeal, kMove } kind = kNone;
    float goal_x = 0, goal_y = 0;
  };
  Intent DecideOrder(int index);
  void MoveToward(int index, float gx, float gy, float max_dist);
  void TryMove(Unit& u, float dx, float dy, const PathingGrid* grid);
  void Fire(int attacker, int target);
  void Damage(int attacker, Unit& target, float amount, int hits);
  bool CanHit(const Unit& attacker, const Unit& target) const;
  const PathingGrid* GridFor(const Unit& u) const;
  const FlowField& Field(int grid, int goal_cell) const;
  bool LineClear(const PathingGrid& g, float x0, float y0, float x1, float y1) const;
  bool MoveAvailable(const Unit& u, int action) const;
  bool TargetAvailable(int agent, int k) const;
  void ApplyAction(int agent, int action);
  float ComputeReward(int game_end);
  int GameEnd() const;  // 1 win, -1 loss, 0 draw (both dead), 2 running
  void UpdateAlive();

  const CombatScenario& scenario_;
  CombatOptions options_;
  EnvironmentSpec spec_;
  int n_agents_ = 0, n_enemies_ = 0, n_units_ = 0;
  int type_bits_ = 0;
  bool ally_shield_ = false, enemy_shield_ = false;
  int move_feat_ = 4, ally_feat_ = 0, enemy_feat_ = 0, own_feat_ = 0;
  int ally_state_ = 0, enemy_state_ = 0;
  int8_t ally_type_index_[kNumUnitTypes];
  int8_t enemy_type_index_[kNumUnitTypes];
  float max_reward_ = 0;
  bool allies_have_healer_ = false;
  std::vector<Unit> units_;
  std::vector<int32_t> last_actions_;  // per agent, -1 before the first step
  std::vector<uint8_t> alive_at_start_;
  std::vector<Body> bodies_;      // scratch for ResolveOverlaps
  std::vector<Intent> intents_;     // scratch for Tick
  std::vector<int> recent_victims_;  // scratch for Tick: AI units hit within the answer window
  float attack_point_x_ = 0, attack_point_y_ = 0;
  int ticks_ = 0;
  mutable std::vector<FlowField> fields_;
  mutable uint64_t field_clock_ = 0;
};

// Creates combat scenario `scenario` with registry options (INVALID_ARGUMENT for bad ones).
absl::StatusOr<std::unique_ptr<CombatEnv>> MakeCombatEnv(const CombatScenario& scenario,
                                                         const EnvironmentOptions& options,
                                                         uint64_t seed);

// Registers every scenario of CombatScenarios() as "combat/<name>" (called by the registry).
void RegisterCombatScenarios();

}  // namespace cadp::combat

namespace cadp {
using combat::RegisterCombatScenarios;
}  // namespace cadp

#endif  // CADP_CORE_ENVS_COMBAT_COMBAT_ENV_H_
