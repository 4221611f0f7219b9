// Error metrics of an estimated calibration against a known truth. Every metric is invariant to the
// unobservable rotation W -> R W, so any solver's output can be scored as it comes.
#pragma once

#include <optional>

#include "magbench/models/calibration.hpp"

namespace magbench {

// The truth of a simulated recording: raw = C B_body + b exactly (noise aside).
struct Truth {
  Matrix3 distortion_matrix = Matrix3::Identity();  // C
  Vector3 offset = Vector3::Zero();                 // b, raw units
  Vector3 field_vector = Vector3::UnitX();          // world frame (north, east, down), field units
  // With an IMU: M, the magnetometer's axes in the body (accelerometer) frame, v_b = M v_m; the body-frame
  // calibration is then W_b = M C^{-1} (body_calibration).
  std::optional<Matrix3> alignment;

  double field_norm() const { return field_vector.norm(); }
  // The noise-free readings of fields given in the sensor frame, one per column: C B_body + b (eq. 4).
  Samples<3> noise_free_readings(const Samples<3>& body_field) const;
  double horizontal_field() const { return field_vector.head<2>().norm(); }
  // W = C^{-1}, o = b, field = |B|.
  Calibration<3> calibration() const;
  // The exact 2-D model of the horizontal channels for rotation about the vertical
  // (docs/algorithms.md (A.9)): y_xy = C2 h + b2, C2 = C[0:2,0:2], b2 = b[0:2] + C[0:2,2] B_v, |h| = B_h.
  Calibration<2> planar_calibration() const;
  // W_b = M C^{-1}, o = b; calibration() when there is no alignment.
  Calibration<3> body_calibration() const;
};

struct ErrorMetrics {
  double offset_error = 0.0;           // |o_est - o|, raw units
  double offset_error_relative = 0.0;  // over the mean radius of the raw ellipsoid (the field in raw units)
  double shape_error = 0.0;            // |M_est - M|_F / |M|_F, M = W^T W scaled to unit determinant
  double gain_error = 0.0;             // ratio of the mean gains of W / field, minus 1
  double magnitude_rms_error = 0.0;    // RMS of |corrected| - |B| on fresh noise-free samples, field units
  double heading_rms_error_deg = 0.0;  // level compass, after the best-fit rotation
  double heading_max_error_deg = 0.0;
};

// Number of fresh noise-free directions (3-D) or headings (2-D and the compass) the metrics use.
inline constexpr int kMetricTestDirections = 2000;
inline constexpr int kMetricHeadings = 360;

// Scores a 3-D calibration, or a planar one against truth.planar_calibration(). The estimate is taken in
// its own field units: it is rescaled by truth_field / estimate.field_norm before the magnitude and
// heading comparisons, so a fit without a reference field is scored on its shape and centre.
// Throws std::invalid_argument when the estimate is singular or not finite.
template <int Dim>
ErrorMetrics evaluate_calibration(const Calibration<Dim>& estimate, const Truth& truth);

// Deterministic, nearly uniform unit vectors (Fibonacci lattice), one per column.
Samples<3> fibonacci_sphere(int count);

}  // namespace magbench
