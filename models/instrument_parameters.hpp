// The instrument parameters of any calibration, in 3-D and in 2-D: its C = W^{-1} in the upper-triangular
// canonical form decomposed as C = S N (models/error_model.hpp: decompose_instrument for 3-D). What the
// refinements on Ceres (solvers/refinement.hpp) estimate and what every calibrate output reports.
//   3-D: theta = (s1, s2, s3, alpha, beta, gamma, o1, o2, o3),  N of eq. (2) of the paper;
//   2-D: theta = (s1, s2, alpha, o1, o2),  C = diag(s1, s2) [[cos alpha, sin alpha], [0, 1]].
#pragma once

#include "magbench/models/calibration.hpp"

namespace magbench {

template <int Dim>
inline constexpr int kShapeParameters = Dim*(Dim + 1) / 2;  // scale factors and angles: 6 or 3
template <int Dim>
inline constexpr int kInstrumentParameters = kShapeParameters<Dim> + Dim;  // with the offset: 9 or 5
template <int Dim>
using ParameterVector = Eigen::Matrix<double, kInstrumentParameters<Dim>, 1>;

// theta of a calibration (any W; its upper-triangular canonical form is used), angles in radians. Throws
// std::invalid_argument when W is singular.
template <int Dim>
ParameterVector<Dim> parameters_of(const Calibration<Dim>& calibration);

}  // namespace magbench
