#include "core/envs/matrix/matrix_games.h"

#include <algorithm>
#include <map>

#include "core/envs/registry.h"
#include "core/util/logging.h"

namespace cadp {
namespace {

// Rows: agent 0's action A, B, C; columns: agent 1's. Sources in docs/environments.md.
const std::map<std::string, MatrixPayoff>& Payoffs() {
  static const auto* payoffs = new std::map<std::string, MatrixPayoff>{
      // QTRAN (Son et al. 2019) and QPLEX (Wang et al. 2021) one-step game.
      {"nonmonotonic", {{{8, -12, -12}, {-12, 0, 0}, {-12, 0, 0}}}},
      // Claus & Boutilier (1998), climbing game.
      {"climbing", {{{11, -30, 0}, {-30, 7, 6}, {0, 0, 5}}}},
      // Claus & Boutilier (1998), penalty game with k = -100.
      {"penalty", {{{10, 0, -100}, {0, 2, 0}, {-100, 0, 10}}}},
  };
  return *payoffs;
}

}  // namespace

const MatrixPayoff& MatrixGamePayoff(const std::string& game) {
  auto it = Payoffs().find(game);
  CADP_CHECK(it != Payoffs().end()) << "unknown matrix game " << game;
  return it->second;
}

MatrixGame::MatrixGame(const MatrixPayoff& payoff, uint64_t seed)
    : Environment(seed), payoff_(payoff) {
  spec_.n_agents = 2;
  spec_.n_actions = 3;
  spec_.obs_size = 1;
  spec_.state_size = 2;
  spec_.episode_limit = 1;
  spec_.unit_dim = 1;
  spec_.obs_feature_names = {"bias"};
  spec_.state_feature_names = {"ally_0/zero", "ally_1/zero"};
  spec_.action_names = {"A", "B", "C"};
}

void MatrixGame::WriteObservations(absl::Span<float> out) const {
  std::fill(out.begin(), out.end(), 1.0f);
}

void MatrixGame::WriteState(absl::Span<float> out) const {
  std::fill(out.begin(), out.end(), 0.0f);
}

void MatrixGame::WriteAvailActions(absl::Span<uint8_t> out) const {
  std::fill(out.begin(), out.end(), uint8_t{1});
}

StepResult MatrixGame::DoStep(absl::Span<const int32_t> actions) {
  StepResult r;
  r.reward = payoff_[actions[0]][actions[1]];
  r.terminated = true;  // one step: a natural end, never a time-limit truncation
  return r;
}

void RegisterMatrixScenarios() {
  const std::map<std::string, std::string> descriptions = {
      {"nonmonotonic", "QTRAN/QPLEX one-step matrix game: optimum (A,A)=8, penalties -12"},
      {"climbing", "Claus & Boutilier climbing game: optimum (A,A)=11 beside -30 penalties"},
      {"penalty", "Claus & Boutilier penalty game (k=-100): optima (A,A) and (C,C) = 10"},
  };
  for (const auto& [game, payoff] : Payoffs()) {
    const MatrixPayoff table = payoff;
    RegisterEnvironment(ScenarioInfo{"matrix/" + game, descriptions.at(game), {}},
                        [table](const EnvironmentOptions&,
                                uint64_t seed) -> absl::StatusOr<std::unique_ptr<Environment>> {
                          return std::make_unique<MatrixGame>(table, seed);
                        });
  }
}

}  // namespace cadp
