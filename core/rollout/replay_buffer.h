// ReplayBuffer: a FIFO ring of whole episodes in PyMARL's padded layout (design section 2,
// cadp-reference section 3.3).
//
// Storage is allocated once for `capacity` episodes of episode_limit + 1 slots; inserting never
// allocates. Sample() draws batch_size distinct episodes uniformly (without replacement) and
// copies them into an EpisodeBatch truncated to the longest sampled episode, whose buffers are
// reused across calls.
//
// Not thread-safe: the run's worker thread owns it.
//
// Example:
//   ReplayBuffer buffer(5000, spec);
//   EpisodeBatch episode = ReplayBuffer::NewEpisode(spec);   // one-episode staging record
//   ... the runner fills episode, then:
//   buffer.Insert(episode, length);
//   if (buffer.CanSample(32)) buffer.Sample(32, rng, &batch);
#ifndef CADP_CORE_ROLLOUT_REPLAY_BUFFER_H_
#define CADP_CORE_ROLLOUT_REPLAY_BUFFER_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "core/envs/environment.h"
#include "core/envs/episode_batch.h"
#include "core/nn/serialize.h"
#include "core/util/rng.h"

namespace cadp {

class ReplayBuffer {
 public:
  ReplayBuffer(int capacity, const EnvironmentSpec& spec);
  // The bytes such a buffer holds (what the constructor allocates).
  static int64_t Bytes(int capacity, const EnvironmentSpec& spec);
  ReplayBuffer(const ReplayBuffer&) = delete;
  ReplayBuffer& operator=(const ReplayBuffer&) = delete;

  // A zeroed one-episode record (batch_size 1, max_t = episode_limit) for the runner to fill, in
  // the layout Insert takes.
  static EpisodeBatch NewEpisode(const EnvironmentSpec& spec);

  // Copies the first `length` transitions (and slot `length`, the final observation) of a
  // one-episode record into the ring, replacing the oldest episode when full.
  void Insert(const EpisodeBatch& episode, int length);

  int size() const { return size_; }
  int capacity() const { return capacity_; }
  bool CanSample(int batch_size) const { return size_ >= batch_size; }

  // Uniform sample of batch_size distinct episodes, truncated to the longest; requires
  // CanSample(batch_size).
  void Sample(int batch_size, Rng& rng, EpisodeBatch* out);

  // The whole buffer (for checkpoint.include_replay) under `prefix`.
  void Save(const std::string& prefix, nn::TensorArchive* archive) const;
  absl::Status Load(const std::string& prefix, const nn::TensorArchive& archive);

 private:
  size_t ObsStride() const { return static_cast<size_t>(slots_) * n_ * obs_size_; }
  size_t StateStride() const { return static_cast<size_t>(slots_) * state_size_; }
  size_t AvailStride() const { return static_cast<size_t>(slots_) * n_ * n_actions_; }
  size_t StepStride() const { return static_cast<size_t>(slots_ - 1); }

  const int capacity_;
  const int slots_;  // episode_limit + 1
  const int n_, obs_size_, state_size_, n_actions_;
  int size_ = 0;
  int next_ = 0;  // ring position of the next insert
  std::vector<float> obs_, state_, reward_;
  std::vector<uint8_t> avail_, terminated_, filled_;
  std::vector<int32_t> actions_, lengths_;
  std::vector<int> order_;  // scratch for sampling without replacement
};

}  // namespace cadp

#endif  // CADP_CORE_ROLLOUT_REPLAY_BUFFER_H_
