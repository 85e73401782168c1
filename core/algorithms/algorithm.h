// Algorithm: the seam between a Run and a training algorithm, and the registry of algorithms by
// name (learner.name), in OpenSpiel's manner: each family registers itself from its own .cc file
// (CADP_REGISTER_ALGORITHM), and cadp_algorithms is linked whole so nothing drops it.
//
// The Run owns the loop (iterations, the CADP phase schedule, evaluation, logging, checkpoint
// files) and knows an algorithm only through this interface. An algorithm owns everything else
// of training: its networks, optimizer and target networks, its data-collection strategy (episode
// replay with epsilon-greedy behaviour for the Q-learner family; on-policy rollouts for
// policy-gradient ones), its RNG streams, the batch type it trains on, and the scalars its
// steps report (metrics(): the one schema table from which the Run writes metrics.jsonl keys and
// checkpoint entries). A new algorithm is its own files plus one registration
// (docs/architecture.md, "Adding an algorithm").
//
// Thread-safety: an Algorithm is used by one thread at a time (the run's worker, or a caller
// while no worker runs); Snapshot() returns an immutable Policy that any thread may use.
// Registration happens during static initialization; lookups afterwards are read-only.
//
// Example:
//   ASSIGN_OR_RETURN(auto algorithm, CreateAlgorithm(setup));   // setup.learner.name
//   RETURN_IF_ERROR(algorithm->PrepareTraining());
//   ASSIGN_OR_RETURN(IterationResult r, algorithm->Iterate(runner, context));
//   std::shared_ptr<const Policy> policy = algorithm->Snapshot();
#ifndef CADP_CORE_ALGORITHMS_ALGORITHM_H_
#define CADP_CORE_ALGORITHMS_ALGORITHM_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/agents/agent_config.h"
#include "core/agents/policy.h"
#include "core/envs/spec.h"
#include "core/learners/learner_config.h"
#include "core/learners/learner_metric.h"
#include "core/mixers/mixer_config.h"
#include "core/nn/serialize.h"
#include "core/rollout/episode_runner.h"
#include "core/rollout/exploration.h"

namespace cadp {

// What an algorithm is built from: the run config's sections it may read, the environment's
// spec and the run's seed.
struct AlgorithmSetup {
  AgentConfig agent;
  MixerConfig mixer;
  LearnerConfig learner;
  ExplorationConfig exploration;
  PruningConfig pruning;
  EnvironmentSpec spec;
  uint64_t seed = 1;
  int parallel_envs = 1;  // runner.parallel_envs: the training environments Iterate gets
};

// What the Run hands one iteration.
struct IterationContext {
  int64_t t_env = 0;    // before the iteration's episodes
  int64_t episode = 0;  // episodes played before them
  // alpha while the run is PRUNING (CADP agents), else 0.
  double pruning_weight = 0;
  // The network that acts while training: centralized for CADP agents (cadp-reference 3.4).
  ExecutionMode behaviour = ExecutionMode::kDecentralized;
  // The run's current acting snapshot (the algorithm's latest Snapshot()); never null.
  const Policy* policy = nullptr;
};

// What one iteration did.
struct IterationResult {
  std::vector<EpisodeSummary> episodes;  // the training episodes it finished, in order
  // Environment steps it took: -1 when they are the finished episodes' lengths (whole episodes);
  // an on-policy rollout steps a fixed count across episode boundaries.
  int64_t env_steps = -1;
  int learner_steps = 0;                 // gradient steps it took
  // metrics() summed over those steps, in metrics()' order (empty when it took none).
  std::vector<double> metric_sums;
};

// The memory an algorithm will hold, estimated from its setup before anything is allocated
// (EstimateRunMemory; a config asking for more than the machine has is refused at creation).
struct AlgorithmMemory {
  int64_t data_bytes = 0;       // collected data: the replay buffer exactly, or the rollouts
  int64_t batch_bytes = 0;      // a training step's tape, by its dominant terms
  int64_t parameter_bytes = 0;  // weights, gradients, optimizer moments, copies
};

class Algorithm {
 public:
  virtual ~Algorithm() = default;

  // The scalars its training steps report, by name, in order.
  virtual const std::vector<LearnerMetric>& metrics() const = 0;
  // Log-record fields that describe collection at t_env (the Q-learner: "epsilon"), in order.
  virtual std::vector<std::pair<std::string, double>> CollectionFields(int64_t t_env) const = 0;

  // Allocates what training holds beyond the weights (the replay buffer) unless it is held:
  // called before each iteration. RESOURCE_EXHAUSTED when memory runs out.
  virtual absl::Status PrepareTraining() = 0;
  // Frees it: a finished run needs only the weights to act, evaluate and export.
  virtual void ReleaseTraining() = 0;

  // One iteration of the run's loop: plays episodes on `runner` (training environments) with
  // its data-collection strategy and trains on what is due. INTERNAL for an environment fault.
  virtual absl::StatusOr<IterationResult> Iterate(EpisodeRunner& runner,
                                                  const IterationContext& context) = 0;

  // A fresh immutable acting snapshot of the current weights.
  virtual std::shared_ptr<const Policy> Snapshot() const = 0;
  // Gradient steps behind the current weights.
  virtual int64_t train_steps() const = 0;

  // Its whole state into the run's checkpoint archive (weights, optimizer, target networks,
  // counters, RNG streams), and with include_data its collected data if it holds any.
  virtual void Save(bool include_data, nn::TensorArchive* archive) const = 0;
  // Restores what Save wrote (the next Iterate is then bit-identical to the saved one's);
  // load_data false leaves stored data unread, and the algorithm holds none until
  // PrepareTraining. NOT_FOUND / INVALID_ARGUMENT for a missing or mis-shaped entry.
  virtual absl::Status Load(const nn::TensorArchive& archive, bool load_data) = 0;
};

struct AlgorithmType {
  // Every member has a default, so a registration names only what it has.
  std::string name = {};  // learner.name: "q_learner"
  std::string description = {};
  // The agent architectures it trains (the value-based learners read Q-values off PyMARL's
  // networks; a policy-gradient learner reads logits off MAPPO's).
  std::vector<AgentArchitecture> architectures = {AgentArchitecture::kPymarl};
  // Checks beyond RunConfig's own (INVALID_ARGUMENT naming the field); may be empty.
  std::function<absl::Status(const AlgorithmSetup&)> validate = {};
  std::function<absl::StatusOr<std::unique_ptr<Algorithm>>(const AlgorithmSetup&)> create = {};
  std::function<AlgorithmMemory(const AlgorithmSetup&)> estimate_memory = {};
};

// Adds a type; CHECK-fails on a duplicate name. Returns true (for static registration).
bool RegisterAlgorithm(AlgorithmType type);
// nullptr when no algorithm has that name.
const AlgorithmType* FindAlgorithmType(absl::string_view name);
// Every registered algorithm, by name.
std::vector<const AlgorithmType*> AlgorithmTypes();
// "q_learner, ..." for error messages.
std::string KnownAlgorithmNames();
// The algorithm setup.learner.name names (INVALID_ARGUMENT for an unknown name, listing the
// known ones, or for a setup its validate refuses).
absl::StatusOr<std::unique_ptr<Algorithm>> CreateAlgorithm(const AlgorithmSetup& setup);

#define CADP_REGISTER_ALGORITHM(id, ...)                                                    \
  namespace {                                                                               \
  [[maybe_unused]] const bool kAlgorithmRegistered_##id = ::cadp::RegisterAlgorithm(__VA_ARGS__); \
  }

}  // namespace cadp

#endif  // CADP_CORE_ALGORITHMS_ALGORITHM_H_
