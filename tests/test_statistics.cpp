// The one set of order statistics every report uses (models/statistics.hpp): which middle value a median of an
// even count is, the nearest-rank 95th percentile, and the robust spread, against values worked by hand.
#include "magbench/models/statistics.hpp"

#include <gtest/gtest.h>

namespace magbench {
namespace {

TEST(Statistics, MedianAveragesTheTwoMiddleValuesOfAnEvenCount) {
  EXPECT_EQ(median({3.0, 1.0, 4.0, 2.0}), 2.5);
  EXPECT_EQ(median({5.0, 1.0, 3.0}), 3.0);
  EXPECT_EQ(median({}), 0.0);
}

TEST(Statistics, MedianHighIsTheUpperMiddleValue) {
  EXPECT_EQ(median_high({3.0, 1.0, 4.0, 2.0}), 3.0);
  EXPECT_EQ(median_high({5.0, 1.0, 3.0}), 3.0);
  EXPECT_EQ(median_high({7.0}), 7.0);
  EXPECT_EQ(median_high({}), 0.0);
}

TEST(Statistics, Percentile95IsTheNearestRank) {
  std::vector<double> hundred, twenty;
  for (int k = 100; k >= 1; --k) hundred.push_back(k);
  for (int k = 1; k <= 20; ++k) twenty.push_back(k);
  EXPECT_EQ(percentile95(hundred), 95.0);  // ceil(95) = 95th smallest
  EXPECT_EQ(percentile95(twenty), 19.0);   // ceil(19) = 19th
  EXPECT_EQ(percentile95({2.0, 1.0}), 2.0);
  EXPECT_EQ(percentile95({}), 0.0);
}

TEST(Statistics, RobustSigmaIgnoresAnOutlier) {
  // |v - 3| = 2 1 0 1 97: median_high 1, whatever the outlier's size.
  EXPECT_DOUBLE_EQ(robust_sigma({1.0, 2.0, 3.0, 4.0, 100.0}, 3.0), kMadToSigma);
  EXPECT_DOUBLE_EQ(robust_sigma({1.0, 2.0, 3.0, 4.0, 1e9}, 3.0), kMadToSigma);
  EXPECT_DOUBLE_EQ(robust_sigma({-2.0, 2.0}, 0.0), 2.0 * kMadToSigma);
}

}  // namespace
}  // namespace magbench
