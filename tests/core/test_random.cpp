#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <set>
#include <thread>
#include <vector>

#include "core/error.h"
#include "core/random.h"

TEST_CASE("splitmix64 matches the reference sequence") {
  // First output of the reference SplitMix64 generator seeded with 0.
  CHECK(mshape::splitmix64(0) == 0xe220a8397b1dcdafULL);
}

TEST_CASE("derive_seed is deterministic and separates its arguments") {
  CHECK(mshape::derive_seed(1, 2, 3) == mshape::derive_seed(1, 2, 3));
  std::set<uint64_t> seen;
  for (uint64_t s = 0; s < 4; ++s)
    for (uint64_t st = 0; st < 4; ++st)
      for (uint64_t i = 0; i < 64; ++i) seen.insert(mshape::derive_seed(s, st, i));
  CHECK(seen.size() == 4 * 4 * 64);
  CHECK(mshape::derive_seed(1, 2, 3) != mshape::derive_seed(2, 1, 3));
  CHECK(mshape::derive_seed(0, 0, 1) != mshape::derive_seed(0, 1, 0));
  CHECK(mshape::stream_id("augment") == mshape::stream_id("augment"));
  CHECK(mshape::stream_id("augment") != mshape::stream_id("noise"));
}

TEST_CASE("per-sample random numbers do not depend on thread count or order") {
  const int n = 257;
  const uint64_t seed = 42, stream = mshape::stream_id("test");
  auto draw = [&](int i) {
    mshape::Rng rng(seed, stream, static_cast<uint64_t>(i));
    return rng.normal() + 10 * rng.uniform() + 100 * rng.randint(0, 7);
  };
  std::vector<double> sequential(n);
  for (int i = 0; i < n; ++i) sequential[i] = draw(i);

  for (int threads : {2, 3, 8}) {
    std::vector<double> parallel(n);
    std::vector<std::thread> pool;
    // Interleaved, reverse-order assignment: thread t takes i = n-1-t, n-1-t-threads, ...
    for (int t = 0; t < threads; ++t)
      pool.emplace_back([&, t] {
        for (int i = n - 1 - t; i >= 0; i -= threads) parallel[i] = draw(i);
      });
    for (auto& th : pool) th.join();
    CHECK(parallel == sequential);
  }
}

TEST_CASE("Rng distributions have the right moments and ranges") {
  mshape::Rng rng(123);
  const int n = 200000;
  double sum = 0, sum2 = 0, umin = 1, umax = 0, usum = 0;
  int heads = 0;
  std::vector<int> counts(5, 0);
  bool in_range = true;
  for (int i = 0; i < n; ++i) {
    double x = rng.normal(2.0, 3.0);
    sum += x;
    sum2 += x * x;
    double u = rng.uniform();
    usum += u;
    umin = std::min(umin, u);
    umax = std::max(umax, u);
    heads += rng.bernoulli(0.3) ? 1 : 0;
    int64_t k = rng.randint(-2, 3);
    in_range = in_range && k >= -2 && k < 3;
    if (!in_range) break;
    counts[static_cast<size_t>(k + 2)]++;
  }
  REQUIRE(in_range);
  double mean = sum / n, var = sum2 / n - mean * mean;
  CHECK(mean == Approx(2.0).margin(0.03));
  CHECK(std::sqrt(var) == Approx(3.0).margin(0.03));
  CHECK(usum / n == Approx(0.5).margin(0.005));
  CHECK(umin >= 0.0);
  CHECK(umax < 1.0);
  CHECK(heads / double(n) == Approx(0.3).margin(0.005));
  for (int c : counts) CHECK(c / double(n) == Approx(0.2).margin(0.005));

  double v = rng.uniform(-1.0, -0.5);
  CHECK(v >= -1.0);
  CHECK(v < -0.5);
  CHECK_FALSE(rng.bernoulli(0.0));
  CHECK(rng.bernoulli(1.0));
  CHECK(rng.randint(5, 6) == 5);
  CHECK_THROWS_AS(rng.randint(3, 3), mshape::Error);
}

TEST_CASE("Rng with the same seed repeats, and works with std::shuffle") {
  mshape::Rng a(7), b(7), c(8);
  for (int i = 0; i < 10; ++i) CHECK(a.next_u64() == b.next_u64());
  CHECK(a.next_u64() != c.next_u64());
  std::vector<int> v1{1, 2, 3, 4, 5, 6, 7, 8}, v2 = v1;
  mshape::Rng r1(99), r2(99);
  std::shuffle(v1.begin(), v1.end(), r1);
  std::shuffle(v2.begin(), v2.end(), r2);
  CHECK(v1 == v2);
}
