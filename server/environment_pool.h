// EnvironmentPool: the environments a server owns, by id, with their episode statistics and
// recorded frames. Plain C++ (no proto types): the gRPC service translates.
//
// Thread-safety: safe for concurrent use. Each environment has its own mutex: concurrent calls on
// one environment are serialized, calls on different environments run in parallel. A batch call
// locks its environments in id order, so two batches never deadlock.
//
// Example:
//   EnvironmentPool pool(/*max_environments=*/1024);
//   ASSIGN_OR_RETURN(auto created, pool.Create("matrix/penalty", 2, 1, {}, false));
//   ASSIGN_OR_RETURN(EnvironmentBatchData b, pool.Reset(created.env_ids, {}));
//   ASSIGN_OR_RETURN(b, pool.Step(created.env_ids, {0, 1, 2, 2}));
#ifndef CADP_SERVER_ENVIRONMENT_POOL_H_
#define CADP_SERVER_ENVIRONMENT_POOL_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/types/span.h"
#include "core/envs/environment.h"
#include "core/envs/registry.h"

namespace cadp {

// Counters of one environment since creation.
struct EnvironmentCounters {
  int64_t episodes = 0;  // finished episodes
  int64_t wins = 0;      // finished won (the spec's win_key: SMAC's battle_won)
  double return_sum = 0;
  int64_t steps = 0;
};

// The state of B environments after a reset or step, dense and env-major.
struct EnvironmentBatchData {
  std::vector<std::string> env_ids;
  EnvironmentSpec spec;                // shared by all environments of the batch
  std::vector<float> observations;     // [B, N, obs_size]
  std::vector<float> state;            // [B, state_size]
  std::vector<uint8_t> avail_actions;  // [B, N, n_actions]
  std::vector<StepResult> results;     // [B]; zero rewards and default info after a reset
};

// What agents see in B environments now, for acting in them (PolicyService.Act).
struct EnvironmentObservations {
  std::string scenario;                // the first environment's
  EnvironmentSpec spec;                // shared by all environments of the batch
  std::vector<float> observations;     // [B, N, obs_size]
  std::vector<uint8_t> avail_actions;  // [B, N, n_actions]
  std::vector<uint64_t> resets;        // [B]: each one's EnvironmentHandle::resets
};

// One server-owned environment. Fields other than `mu`-guarded ones are fixed at creation.
struct EnvironmentHandle {
  std::string env_id;
  std::string scenario;
  uint64_t seed = 0;
  std::map<std::string, std::string> options;
  bool record_frames = false;

  mutable absl::Mutex mu;
  std::unique_ptr<Environment> env ABSL_GUARDED_BY(mu);
  EnvironmentCounters counters ABSL_GUARDED_BY(mu);
  double episode_return ABSL_GUARDED_BY(mu) = 0;
  std::vector<Frame> frames ABSL_GUARDED_BY(mu);  // the current (or last) episode
  // Counts resets, so per-episode state kept elsewhere (a policy's recurrent state) can tell
  // that a new episode began.
  uint64_t resets ABSL_GUARDED_BY(mu) = 0;
};

// A snapshot of one environment for listings.
struct EnvironmentListing {
  std::string env_id;
  std::string scenario;
  uint64_t seed = 0;
  std::map<std::string, std::string> options;
  bool record_frames = false;
  int episode_step = 0;
  bool needs_reset = true;
  EnvironmentCounters counters;
};

class EnvironmentPool {
 public:
  explicit EnvironmentPool(int max_environments) : max_environments_(max_environments) {}
  EnvironmentPool(const EnvironmentPool&) = delete;
  EnvironmentPool& operator=(const EnvironmentPool&) = delete;

  struct Created {
    std::vector<std::string> env_ids;
    EnvironmentSpec spec;
  };

  // Creates `count` environments; environment i gets seed + i. NOT_FOUND (scenario),
  // INVALID_ARGUMENT (options, count < 1), RESOURCE_EXHAUSTED (over max_environments; nothing is
  // created then).
  absl::StatusOr<Created> Create(const std::string& scenario, int count, uint64_t seed,
                                 const std::map<std::string, std::string>& options,
                                 bool record_frames);

  // Starts a new episode in each environment; `seeds` is empty or one per id.
  absl::StatusOr<EnvironmentBatchData> Reset(absl::Span<const std::string> env_ids,
                                             absl::Span<const uint64_t> seeds);

  // Steps each environment with its n_agents actions (env-major). Every environment is checked
  // before any is stepped: on error nothing changes. Errors: see Environment::Step, plus
  // NOT_FOUND and INVALID_ARGUMENT for a wrong total number of actions or mixed scenarios.
  absl::StatusOr<EnvironmentBatchData> Step(absl::Span<const std::string> env_ids,
                                            absl::Span<const int32_t> actions);

  // The observations and masks of `env_ids` without stepping them. FAILED_PRECONDITION for an
  // environment that must be reset first, INVALID_ARGUMENT for environments of different sizes,
  // errors of Find.
  absl::StatusOr<EnvironmentObservations> Observe(absl::Span<const std::string> env_ids) const;

  // The handles of `env_ids`, in the order given. NOT_FOUND for an unknown id, INVALID_ARGUMENT
  // for an empty list or a duplicate id.
  absl::StatusOr<std::vector<std::shared_ptr<EnvironmentHandle>>> Find(
      absl::Span<const std::string> env_ids) const;

  // Recorded frames of the current or last episode and whether that episode ended.
  absl::StatusOr<std::pair<std::vector<Frame>, bool>> Frames(const std::string& env_id) const;

  // Listings of `env_ids` (all when empty), sorted by id.
  absl::StatusOr<std::vector<EnvironmentListing>> List(absl::Span<const std::string> env_ids) const;

  // Closes environments; NOT_FOUND if any id is unknown (nothing is closed then).
  absl::StatusOr<int> Close(absl::Span<const std::string> env_ids);

  int max_environments() const { return max_environments_; }
  int size() const;

 private:
  const int max_environments_;
  mutable absl::Mutex mu_;
  absl::flat_hash_map<std::string, std::shared_ptr<EnvironmentHandle>> handles_
      ABSL_GUARDED_BY(mu_);
  int64_t next_id_ ABSL_GUARDED_BY(mu_) = 1;
};

}  // namespace cadp

#endif  // CADP_SERVER_ENVIRONMENT_POOL_H_
