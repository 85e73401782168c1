// Rng: a small, fast, deterministic random stream (xoshiro256**, seeded through SplitMix64).
//
// The same seed gives the same sequence on every platform and compiler: unlike the standard
// <random> distributions, every draw below is defined here. The state is four words, so a run can
// save and restore it in a checkpoint (State()/SetState()). Not thread-safe: one stream per user.
//
// Example:
//   cadp::Rng rng(/*seed=*/1);
//   int action = rng.UniformInt(n_actions);
//   cadp::Rng exploration = rng.Fork(/*stream=*/2);  // an independent stream
#ifndef CADP_CORE_UTIL_RNG_H_
#define CADP_CORE_UTIL_RNG_H_

#include <array>
#include <cmath>
#include <cstdint>

namespace cadp {

class Rng {
 public:
  using State = std::array<uint64_t, 4>;

  explicit Rng(uint64_t seed = 0) { Seed(seed); }

  // Restarts the stream at `seed`.
  void Seed(uint64_t seed) {
    uint64_t x = seed;
    for (auto& word : s_) word = SplitMix64(x);
  }

  // A new stream whose sequence is independent of this one (derived from this stream's seed
  // material and `stream`, without advancing this stream).
  Rng Fork(uint64_t stream) const {
    uint64_t x = s_[0] ^ (s_[3] * 0x9E3779B97F4A7C15ULL) ^ (stream * 0xD1B54A32D192ED03ULL);
    Rng child;
    for (auto& word : child.s_) word = SplitMix64(x);
    return child;
  }

  // 64 uniformly random bits.
  uint64_t Next() {
    const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = Rotl(s_[3], 45);
    return result;
  }

  // Uniform in [0, 1) with 53 bits of precision.
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }
  // Uniform in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }

  // Uniform integer in [0, n); n must be positive. Lemire's multiply-shift with rejection,
  // unbiased.
  uint64_t UniformInt(uint64_t n) {
    __extension__ using Uint128 = unsigned __int128;
    Uint128 m = static_cast<Uint128>(Next()) * n;
    uint64_t low = static_cast<uint64_t>(m);
    if (low < n) {
      const uint64_t threshold = (0 - n) % n;
      while (low < threshold) {
        m = static_cast<Uint128>(Next()) * n;
        low = static_cast<uint64_t>(m);
      }
    }
    return static_cast<uint64_t>(m >> 64);
  }

  // Standard normal by the Box-Muller transform (one draw per call; no cached second value, so the
  // state alone defines the stream).
  double Normal() {
    double u1 = Uniform();
    while (u1 <= 0.0) u1 = Uniform();
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586476925286766559 * u2);
  }

  const State& state() const { return s_; }
  void set_state(const State& s) { s_ = s; }

 private:
  static uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  static uint64_t SplitMix64(uint64_t& x) {
    uint64_t z = (x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }

  State s_{};
};

}  // namespace cadp

#endif  // CADP_CORE_UTIL_RNG_H_
