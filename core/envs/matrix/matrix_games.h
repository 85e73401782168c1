// One-step cooperative matrix games as scenarios "matrix/<game>".
//
// Two agents each pick one of three actions once; the team reward is the payoff of the joint
// action and the episode ends (terminated, never truncated). Every action is always available.
// Observations are one constant feature (1.0); the state is all zeros with unit_dim 1, so only the
// agents' ids and the learned values distinguish anything - the classic value-factorisation tests.
//
//   matrix/nonmonotonic  the QTRAN/QPLEX paper's game: optimum (A,A) = 8, penalties -12
//   matrix/climbing      Claus & Boutilier (1998): optimum 11 beside -30 penalties
//   matrix/penalty       Claus & Boutilier (1998) with k = -100: two optima of 10
//
// Thread-safety: as Environment (external synchronization required).
#ifndef CADP_CORE_ENVS_MATRIX_MATRIX_GAMES_H_
#define CADP_CORE_ENVS_MATRIX_MATRIX_GAMES_H_

#include <array>
#include <string>

#include "core/envs/environment.h"

namespace cadp {

// Payoff table: payoff[a1][a2] for agent 0's action a1 and agent 1's action a2.
using MatrixPayoff = std::array<std::array<float, 3>, 3>;

// The payoff of registered game `game` ("nonmonotonic", "climbing" or "penalty").
const MatrixPayoff& MatrixGamePayoff(const std::string& game);

class MatrixGame final : public Environment {
 public:
  MatrixGame(const MatrixPayoff& payoff, uint64_t seed);

  const EnvironmentSpec& spec() const override { return spec_; }
  void WriteObservations(absl::Span<float> out) const override;
  void WriteState(absl::Span<float> out) const override;
  void WriteAvailActions(absl::Span<uint8_t> out) const override;

 protected:
  void DoReset() override {}
  StepResult DoStep(absl::Span<const int32_t> actions) override;
  bool IsActionAvailable(int, int) const override { return true; }

 private:
  MatrixPayoff payoff_;
  EnvironmentSpec spec_;
};

// Registers matrix/nonmonotonic, matrix/climbing and matrix/penalty (called by the registry).
void RegisterMatrixScenarios();

}  // namespace cadp

#endif  // CADP_CORE_ENVS_MATRIX_MATRIX_GAMES_H_
