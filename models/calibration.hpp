// What a calibration is: the one convention of the suite.
//
//   corrected = W * (raw - offset),   |corrected| ~= field_norm
//
// W (compensation_matrix) plays the role of C^{-1} of the error model, and offset that of b. Scalar
// (magnitude-only) data fix W only up to a left rotation, W -> R W: only M = W^T W and the offset are
// identifiable. Two canonical forms pick one representative: the symmetric positive-definite polar
// factor (the "minimal rotation" choice) and the upper-triangular factor with a positive diagonal (the
// Cholesky factor of W^T W, for which C = W^{-1} is the paper's S N).
#pragma once

#include <cmath>
#include <string>

#include "magbench/models/types.hpp"

namespace magbench {

enum class CanonicalForm { kSymmetric, kUpperTriangular };

template <int Dim>
struct Calibration {
  static constexpr int kDim = Dim;
  Matrix<Dim> compensation_matrix = Matrix<Dim>::Identity();  // W
  Vector<Dim> offset = Vector<Dim>::Zero();                   // o, raw units
  double field_norm = 1.0;                                    // |W (raw - o)| for a perfect sample

  // corrected = W (raw - o), for one sample or a block of them (one per column).
  template <typename Derived>
  Eigen::Matrix<double, Dim, Derived::ColsAtCompileTime> apply(const Eigen::MatrixBase<Derived>& raw) const {
    return compensation_matrix * (raw.colwise() - offset);
  }
  // M = W^T W, the rotation-invariant part of W.
  Matrix<Dim> metric() const { return compensation_matrix.transpose() * compensation_matrix; }
  // RMS of |W (raw - o)| - field over the samples (field units): what a fit leaves on its own data. One
  // pass of fixed-size arithmetic on the contiguous columns (a transposed, structure-of-arrays version
  // measured slower: the transposition costs more than the vectorisation saves).
  double residual_rms(const Samples<Dim>& samples) const {
    const Matrix<Dim> w = compensation_matrix;
    const Vector<Dim> o = offset;
    double sum_sq = 0.0;
    for (Eigen::Index i = 0; i < samples.cols(); ++i) {
      const Vector<Dim> x = w * (Vector<Dim>(samples.col(i)) - o);
      const double r = std::sqrt(x.squaredNorm()) - field_norm;
      sum_sq += r * r;
    }
    return std::sqrt(sum_sq / static_cast<double>(samples.cols()));
  }
};

// The one check of a calibration before it is applied, exported or scored: every value finite, the field
// positive, the offset and the field within 1e-30 .. 1e30 (the band of readings and fields the solvers
// accept), W's singular values within 1e-60 .. 1e60 (a field over a reading's scale, both in that band),
// and W's condition number (largest over smallest singular value) at most
// kMaxConditionNumber. 1e6 is far beyond any physical sensor (soft iron and scale errors give a few),
// and keeps about ten digits in W^-1 and four in W^T W (condition 1e12) in double precision. Returns why the
// calibration cannot be used, or an empty string.
inline constexpr double kMaxConditionNumber = 1e6;
// The reference fields a calibration represents (and the solvers and scenarios accept): W scales with the
// field, and beyond these (with readings anywhere in the band check_samples accepts, 1e-30 .. 1e30) W, W^T W
// or det W would leave double's range.
inline constexpr double kSmallestField = 1e-30, kLargestField = 1e30;
template <int Dim>
std::string calibration_problem(const Calibration<Dim>& calibration);

// The same calibration in a canonical form (the same M, offset and field). Throws std::invalid_argument
// when W is singular or not finite.
template <int Dim>
Calibration<Dim> to_canonical(const Calibration<Dim>& calibration, CanonicalForm form);

// W from M = W^T W in a canonical form. Throws std::invalid_argument when M is not positive definite.
template <int Dim>
Matrix<Dim> compensation_from_metric(const Matrix<Dim>& metric, CanonicalForm form);

// The calibration that undoes a known distortion y = C B + b (the truth of a simulation).
Calibration<3> calibration_from_distortion(const Matrix3& distortion_matrix, const Vector3& offset, double field_norm);

}  // namespace magbench
