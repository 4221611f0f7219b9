#include "magbench/quality/planarity.hpp"

#include <fmt/format.h>

#include <cmath>

namespace magbench {

std::optional<Finding> not_planar_finding(const Samples<3>& xyz) {
  if (xyz.cols() < 2) return std::nullopt;
  const Vector3 mean = xyz.rowwise().mean();
  const Vector3 variance = (xyz.colwise() - mean).rowwise().squaredNorm() / static_cast<double>(xyz.cols());
  const double horizontal = std::sqrt(0.5 * (variance(0) + variance(1)));
  const double ratio = std::sqrt(variance(2)) / horizontal;
  if (!(horizontal > 0.0) || !(ratio > kMaxVerticalSpreadRatio)) return std::nullopt;
  return Finding{fmt::format("not planar: the z readings spread {:.0f} % as much as x and y (a level turn keeps z "
                             "constant): the sensor did not turn in a horizontal plane, which the 2-D model assumes",
                             100.0 * ratio),
                 "calibrate in 3-D (without --planar), or record again turning the sensor level"};
}

}  // namespace magbench
