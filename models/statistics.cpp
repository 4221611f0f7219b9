#include "magbench/models/statistics.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace magbench {

double median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const std::size_t n = values.size();
  return n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

double median_high(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const auto middle = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), middle, values.end());
  return *middle;
}

double percentile95(std::vector<double> values) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const auto rank = static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(values.size())));
  return values[std::max<std::size_t>(rank, 1) - 1];
}

double robust_sigma(const std::vector<double>& values, double centre) {
  std::vector<double> deviation(values.size());
  std::transform(values.begin(), values.end(), deviation.begin(), [centre](double v) { return std::abs(v - centre); });
  return kMadToSigma * median_high(std::move(deviation));
}

}  // namespace magbench
