// Small value types shared by the whole suite.
//
// Convention, written once for the whole project (see calibration.hpp):
//   column vectors, one sample per column, corrected = W * (raw - offset).
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>

namespace magbench {

template <int Dim>
using Vector = Eigen::Matrix<double, Dim, 1>;
template <int Dim>
using Matrix = Eigen::Matrix<double, Dim, Dim>;
// Samples are stored one per column in a contiguous block, so hot loops vectorise.
template <int Dim>
using Samples = Eigen::Matrix<double, Dim, Eigen::Dynamic>;

using Vector3 = Vector<3>;
using Matrix3 = Matrix<3>;

// Bad input from a user (a file, a scenario, a flag): the program exits with code 2.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double deg_to_rad(double degrees) { return degrees * kPi / 180.0; }
inline constexpr double rad_to_deg(double radians) { return radians * 180.0 / kPi; }

}  // namespace magbench
