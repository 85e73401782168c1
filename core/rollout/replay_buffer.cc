#include "core/rollout/replay_buffer.h"

#include <algorithm>
#include <cstring>

#include "core/util/logging.h"
#include "core/util/status_macros.h"

namespace cadp {

ReplayBuffer::ReplayBuffer(int capacity, const EnvironmentSpec& spec)
    : capacity_(capacity),
      slots_(spec.episode_limit + 1),
      n_(spec.n_agents),
      obs_size_(spec.obs_size),
      state_size_(spec.state_size),
      n_actions_(spec.n_actions) {
  const size_t c = capacity;
  obs_.resize(c * ObsStride());
  state_.resize(c * StateStride());
  avail_.resize(c * AvailStride());
  actions_.resize(c * StepStride() * n_);
  reward_.resize(c * StepStride());
  terminated_.resize(c * StepStride());
  filled_.resize(c * StepStride());
  lengths_.resize(c);
  order_.resize(c);
}

int64_t ReplayBuffer::Bytes(int capacity, const EnvironmentSpec& spec) {
  // Mirrors the constructor's vectors, per episode.
  const int64_t slots = spec.episode_limit + 1, steps = spec.episode_limit, n = spec.n_agents;
  const int64_t per_episode =
      sizeof(float) * (slots * n * spec.obs_size + slots * spec.state_size + steps) +
      sizeof(uint8_t) * (slots * n * spec.n_actions + 2 * steps) +
      sizeof(int32_t) * (steps * n + 1) + sizeof(int);
  return capacity * per_episode;
}

EpisodeBatch ReplayBuffer::NewEpisode(const EnvironmentSpec& spec) {
  EpisodeBatch e;
  e.batch_size = 1;
  e.max_t = spec.episode_limit;
  e.n_agents = spec.n_agents;
  e.obs_size = spec.obs_size;
  e.state_size = spec.state_size;
  e.n_actions = spec.n_actions;
  e.Resize();
  return e;
}

void ReplayBuffer::Insert(const EpisodeBatch& episode, int length) {
  CADP_CHECK(episode.batch_size == 1 && episode.max_t == slots_ - 1 && length >= 1 &&
             length < slots_);
  const size_t i = next_;
  const size_t used_slots = length + 1;
  // Copy the used prefix and zero the rest: sampled padding must read as empty.
  auto put = [&](auto& dst, const auto& src, size_t stride, size_t per_slot, size_t used) {
    auto* base = dst.data() + i * stride;
    std::copy(src.begin(), src.begin() + used * per_slot, base);
    std::fill(base + used * per_slot, base + stride, 0);
  };
  put(obs_, episode.obs, ObsStride(), static_cast<size_t>(n_) * obs_size_, used_slots);
  put(state_, episode.state, StateStride(), state_size_, used_slots);
  put(avail_, episode.avail_actions, AvailStride(), static_cast<size_t>(n_) * n_actions_,
      used_slots);
  put(actions_, episode.actions, StepStride() * n_, n_, length);
  put(reward_, episode.reward, StepStride(), 1, length);
  put(terminated_, episode.terminated, StepStride(), 1, length);
  put(filled_, episode.filled, StepStride(), 1, length);
  lengths_[i] = length;
  next_ = (next_ + 1) % capacity_;
  size_ = std::min(size_ + 1, capacity_);
}

void ReplayBuffer::Sample(int batch_size, Rng& rng, EpisodeBatch* out) {
  CADP_CHECK(CanSample(batch_size));
  // Partial Fisher-Yates over [0, size): the first batch_size entries are a uniform sample
  // without replacement. Resetting the scratch order first keeps sampling a function of the RNG
  // state alone (checkpoints restore bit-exactly).
  for (int k = 0; k < size_; ++k) order_[k] = k;
  int longest = 0;
  for (int k = 0; k < batch_size; ++k) {
    const int j = k + static_cast<int>(rng.UniformInt(size_ - k));
    std::swap(order_[k], order_[j]);
    longest = std::max(longest, lengths_[order_[k]]);
  }
  out->batch_size = batch_size;
  out->max_t = longest;
  out->n_agents = n_;
  out->obs_size = obs_size_;
  out->state_size = state_size_;
  out->n_actions = n_actions_;
  out->Resize();
  const size_t t = longest;
  for (int k = 0; k < batch_size; ++k) {
    const size_t src = order_[k];
    auto take = [&](auto& dst, const auto& from, size_t stride, size_t per_slot, size_t n_slots) {
      std::copy(from.begin() + src * stride, from.begin() + src * stride + n_slots * per_slot,
                dst.begin() + k * n_slots * per_slot);
    };
    take(out->obs, obs_, ObsStride(), static_cast<size_t>(n_) * obs_size_, t + 1);
    take(out->state, state_, StateStride(), state_size_, t + 1);
    take(out->avail_actions, avail_, AvailStride(), static_cast<size_t>(n_) * n_actions_, t + 1);
    take(out->actions, actions_, StepStride() * n_, n_, t);
    take(out->reward, reward_, StepStride(), 1, t);
    take(out->terminated, terminated_, StepStride(), 1, t);
    take(out->filled, filled_, StepStride(), 1, t);
  }
}

namespace {

template <typename V>
void PutBytes(nn::TensorArchive* archive, const std::string& name, const V& v) {
  // The archive stores matrices; the buffer's mixed-type arrays travel bit-exactly as their raw
  // bytes packed 8 per float64 element.
  const size_t bytes = v.size() * sizeof(typename V::value_type);
  nn::Matrix<double> m(1, static_cast<Eigen::Index>((bytes + 7) / 8));
  m.setZero();
  std::memcpy(m.data(), v.data(), bytes);
  archive->PutMatrix(name, {1, m.cols()}, m);
}

template <typename V>
absl::Status GetBytes(const nn::TensorArchive& archive, const std::string& name, V& v) {
  const size_t bytes = v.size() * sizeof(typename V::value_type);
  nn::Matrix<double> m;
  const int64_t words = static_cast<int64_t>((bytes + 7) / 8);
  RETURN_IF_ERROR(archive.GetMatrix(name, {1, words}, 1, words, &m));
  std::memcpy(v.data(), m.data(), bytes);
  return absl::OkStatus();
}

}  // namespace

void ReplayBuffer::Save(const std::string& prefix, nn::TensorArchive* archive) const {
  archive->PutInt(prefix + ".size", size_);
  archive->PutInt(prefix + ".next", next_);
  PutBytes(archive, prefix + ".obs", obs_);
  PutBytes(archive, prefix + ".state", state_);
  PutBytes(archive, prefix + ".avail", avail_);
  PutBytes(archive, prefix + ".actions", actions_);
  PutBytes(archive, prefix + ".reward", reward_);
  PutBytes(archive, prefix + ".terminated", terminated_);
  PutBytes(archive, prefix + ".filled", filled_);
  PutBytes(archive, prefix + ".lengths", lengths_);
}

absl::Status ReplayBuffer::Load(const std::string& prefix, const nn::TensorArchive& archive) {
  ASSIGN_OR_RETURN(int64_t size, archive.GetInt(prefix + ".size"));
  ASSIGN_OR_RETURN(int64_t next, archive.GetInt(prefix + ".next"));
  if (size < 0 || size > capacity_ || next < 0 || next >= capacity_) {
    return absl::DataLossError("replay buffer state does not fit this run's buffer");
  }
  RETURN_IF_ERROR(GetBytes(archive, prefix + ".obs", obs_));
  RETURN_IF_ERROR(GetBytes(archive, prefix + ".state", state_));
  RETURN_IF_ERROR(GetBytes(archive, prefix + ".avail", avail_));
  RETURN_IF_ERROR(GetBytes(archive, prefix + ".actions", actions_));
  RETURN_IF_ERROR(GetBytes(archive, prefix + ".reward", reward_));
  RETURN_IF_ERROR(GetBytes(archive, prefix + ".terminated", terminated_));
  RETURN_IF_ERROR(GetBytes(archive, prefix + ".filled", filled_));
  RETURN_IF_ERROR(GetBytes(archive, prefix + ".lengths", lengths_));
  size_ = static_cast<int>(size);
  next_ = static_cast<int>(next);
  return absl::OkStatus();
}

}  // namespace cadp
