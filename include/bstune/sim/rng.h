// Seeded random numbers for measurement noise: xoshiro256++ with a Box–Muller normal. Each
// simulation run owns its generator (no global state), so runs are thread-safe and a seed gives
// the same sequence on every platform with IEEE doubles.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace bstune {

class DrawnNormals;

class Rng {
 public:
  explicit Rng(uint64_t seed = 1) { Seed(seed); }

  void Seed(uint64_t seed) {
    uint64_t z = seed;
    for (uint64_t& s : s_) s = SplitMix64(&z);
    has_spare_ = false;
    replay_ = replay_end_ = nullptr;
  }

  uint64_t NextU64() {
    const uint64_t result = Rotl(s_[0] + s_[3], 23) + s_[0];
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = Rotl(s_[3], 45);
    return result;
  }

  /// Gives `drawn`'s normals, then goes on as its generator after them (DrawnNormals). Only
  /// Normal() replays: Uniform() and NextU64() while the normals last are not the seed's.
  /// `drawn` must outlive the replay.
  inline void Replay(const DrawnNormals& drawn);

  /// Uniform in (0, 1).
  double Uniform() { return (static_cast<double>(NextU64() >> 11) + 0.5) * 0x1.0p-53; }

  /// Standard normal.
  double Normal() {
    if (replay_ != replay_end_) return *replay_++;
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double radius = std::sqrt(-2.0 * std::log(Uniform()));
    const double angle = 2.0 * std::numbers::pi * Uniform();
    spare_ = radius * std::sin(angle);
    has_spare_ = true;
    return radius * std::cos(angle);
  }

 private:
  static uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  static uint64_t SplitMix64(uint64_t* state) {
    uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  uint64_t s_[4];
  double spare_ = 0.0;
  bool has_spare_ = false;
  const double* replay_ = nullptr;  // the replayed normals left: [replay_, replay_end_)
  const double* replay_end_ = nullptr;
};

/// The first `count` normals of Rng(seed), drawn once for the many runs that replay them
/// (Rng::Replay): the noise of a tuning case is the same at every evaluation, so it need not be
/// drawn again. A replaying run draws what Rng(seed) would, bit for bit, however many it draws:
/// past the kept ones its generator is Rng(seed) after them. 8 bytes a normal.
class DrawnNormals {
 public:
  DrawnNormals(uint64_t seed, size_t count) : seed_(seed), after_(seed) {
    values_.resize(count);
    for (double& v : values_) v = after_.Normal();
  }
  uint64_t seed() const { return seed_; }
  size_t size() const { return values_.size(); }

 private:
  friend class Rng;
  uint64_t seed_;
  Rng after_;
  std::vector<double> values_;
};

void Rng::Replay(const DrawnNormals& drawn) {
  *this = drawn.after_;
  replay_ = drawn.values_.data();
  replay_end_ = replay_ + drawn.values_.size();
}

}  // namespace bstune
