// Order statistics of a list of figures, written once for the whole suite. Each takes its values by copy
// (it reorders them) and returns 0 for an empty list.
#pragma once

#include <vector>

namespace magbench {

// The consistency constant of the median absolute deviation: for Gaussian data 1.4826 x MAD estimates the
// standard deviation (1 / Phi^{-1}(3/4) = 1.482602...).
inline constexpr double kMadToSigma = 1.4826;

// The median: the middle value, or for an even count the mean of the two middle values (what a table of
// trials reports).
double median(std::vector<double> values);
// The upper of the two middle values for an even count (Python's statistics.median_high): always one of the
// values, found by a partial sort. The robust spreads below use it.
double median_high(std::vector<double> values);
// The 95th percentile by the nearest-rank rule: the ceil(0.95 n)-th smallest value.
double percentile95(std::vector<double> values);
// kMadToSigma x median_high(|v - centre|): a standard deviation that a minority of outliers does not move.
double robust_sigma(const std::vector<double>& values, double centre);

}  // namespace magbench
