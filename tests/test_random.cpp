// The simulator's random numbers (simulate/random.cpp): deterministic per seed, normal deviates with the
// moments of the normal distribution.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

#include "magbench/simulate/random.hpp"

namespace magbench {
namespace {

TEST(Random, IsDeterministicAndSeedDependent) {
  Random a(5), b(5), c(6);
  for (int i = 0; i < 100; ++i) {
    const std::uint64_t x = a.next_u64();
    EXPECT_EQ(x, b.next_u64());
    EXPECT_NE(x, c.next_u64());
  }
}

TEST(Random, NormalHasUnitMomentsWithinSamplingError) {
  Random rng(123);
  const int n = 200000;
  double sum = 0.0, sum_sq = 0.0, sum_4 = 0.0;
  for (int i = 0; i < n; ++i) {
    const double x = rng.normal();
    sum += x;
    sum_sq += x * x;
    sum_4 += x * x * x * x;
  }
  // Standard errors: mean 1/sqrt(n), variance sqrt(2/n), fourth moment sqrt(96/n); 5 of them.
  EXPECT_NEAR(sum / n, 0.0, 5.0 / std::sqrt(n));
  EXPECT_NEAR(sum_sq / n, 1.0, 5.0 * std::sqrt(2.0 / n));
  EXPECT_NEAR(sum_4 / n, 3.0, 5.0 * std::sqrt(96.0 / n));
}

}  // namespace
}  // namespace magbench
