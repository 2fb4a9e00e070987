#pragma once
// Seeded, reproducible random numbers that do not depend on thread count or
// scheduling: every random draw belongs to a (seed, stream, index) triple,
// e.g. (run seed, "augment" stream, sample index), and derive_seed() maps the
// triple to an independent 64-bit seed by counter-based hashing. A worker
// processing sample i builds Rng(seed, stream, i) and gets the same numbers
// whichever thread runs it and in whatever order. All algorithms here are
// fully specified (no std:: distributions, whose output differs between
// standard libraries), so results are identical across platforms.

#include <cstdint>
#include <limits>
#include <string>

namespace mshape {

// SplitMix64 finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mixer.
uint64_t splitmix64(uint64_t x);

// Seed for element `index` of stream `stream` under run seed `seed`; distinct
// triples give (statistically) independent seeds.
uint64_t derive_seed(uint64_t seed, uint64_t stream, uint64_t index = 0);

// Stream id from a name (FNV-1a 64), e.g. stream_id("augment").
uint64_t stream_id(const std::string& name);

// xoshiro256** (Blackman, Vigna 2018) seeded through SplitMix64. Satisfies
// UniformRandomBitGenerator, so it also works with std::shuffle.
class Rng {
 public:
  using result_type = uint64_t;
  explicit Rng(uint64_t seed = 0);
  Rng(uint64_t seed, uint64_t stream, uint64_t index) : Rng(derive_seed(seed, stream, index)) {}

  static constexpr result_type min() { return 0; }
  static constexpr result_type max() { return std::numeric_limits<uint64_t>::max(); }
  result_type operator()() { return next_u64(); }

  uint64_t next_u64();
  // Uniform in [0, 1) with 53 random bits.
  double uniform();
  // Uniform in [lo, hi).
  double uniform(double lo, double hi);
  // Gaussian N(mean, stddev²) (Box-Muller; the second value is cached).
  double normal(double mean = 0.0, double stddev = 1.0);
  // True with probability p (p clamped to [0, 1]).
  bool bernoulli(double p);
  // Uniform integer in [lo, hi) (unbiased; Lemire's method). Requires lo < hi.
  int64_t randint(int64_t lo, int64_t hi);

 private:
  uint64_t s_[4];
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace mshape
