// The magnetometer aligned to the accelerometer (docs/alignment.md): after any magnitude-only calibration
// (W known up to a rotation), the rotation R from the calibrated magnetometer frame into the accelerometer
// frame and the field's inclination, from the dot-product invariant  u_k . R n_k = -sin(dip)  (u the
// accelerometer's direction, up when at rest; n the calibrated field direction). A closed-form start
// (docs/alignment.md section 2), then a joint refinement on Ceres of W_b = R W, the offset and the dip with
// the magnitude and dot-product residuals weighted by their noise (section 3).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "magbench/models/calibration.hpp"

namespace magbench {

struct AlignmentOptions {
  // Samples whose accelerometer magnitude differs from the median magnitude by more than this share of it
  // are dropped as moving (linear acceleration): 0.05 g of it tilts the measured vertical by up to 2.9 deg.
  double accel_tolerance = 0.05;
  // With a gyroscope: samples turning faster than this are dropped (rad/s; 3 rad/s = 172 deg/s), where a
  // head off its centre of rotation feels centripetal acceleration and timing skew between sensors shows.
  double max_rate_rad_s = 3.0;
  // With a gyroscope and a sample period > 0: the joint refinement adds the constraint that the field is constant
  // in the world, m_{k+1} = exp(-[omega_k dt]x) m_k (dm/dt = -omega x m; docs/alignment.md section 10), between
  // consecutive static samples, omega_k the body rate over the step to the next sample (rad/s, the simulator's
  // convention), with the gyroscope's bias as three more unknowns. 0: off (the gyroscope only rejects samples).
  double gyro_constraint_period_s = 0.0;
  bool refine = true;        // false: the closed-form start only
  int max_iterations = 100;  // of each Ceres pass
};

struct AlignmentSummary {
  bool ok = false;
  std::string message;         // why not, when !ok
  bool degenerate = false;     // !ok because of the data (too few static samples, attitudes), not the solver
  Calibration<3> calibration;  // W_b = R W in the accelerometer frame, its offset and field
  Matrix3 alignment = Matrix3::Identity();       // R: calibrated magnetometer frame -> accelerometer frame
  Vector3 roll_pitch_yaw_deg = Vector3::Zero();  // R = Rz(yaw) Ry(pitch) Rx(roll)
  Vector3 sigma_deg = Vector3::Zero();           // standard deviations of roll, pitch and yaw
  Vector3 rotation_sigma_deg = Vector3::Zero();  // of the small rotation vector about x, y, z (body frame)
  double inclination_deg = 0.0;                  // dip of the field below the horizontal (positive down)
  double inclination_sigma_deg = 0.0;
  double start_inclination_deg = 0.0;  // closed form
  Matrix3 start_alignment = Matrix3::Identity();
  int samples_used = 0;
  int dropped_accel = 0;                // |a| far from the median
  int dropped_gyro = 0;                 // turning too fast
  double magnitude_sigma = 0.0;         // estimated noise of |W(y-o)| - F, field units
  double dot_sigma = 0.0;               // estimated noise of u . n, dimensionless
  double dip_spread_deg = 0.0;          // std of the gravity-field angle over the used samples, after alignment
  int gyro_pairs = 0;                   // consecutive static pairs under the constant-field constraint (0: off)
  Vector3 gyro_bias = Vector3::Zero();  // estimated with the constraint, rad/s
  double gyro_sigma = 0.0;              // estimated noise of the constraint's residual, field units per axis
  std::string ceres_report;             // ceres::Solver::Summary::BriefReport() of the last pass
  std::vector<int> used_indices;        // the samples kept, increasing

  std::string BriefReport() const;
};

// `calibration`: any magnitude-only fit of `magnetometer` (raw, one sample per column). `accelerometer` in
// any unit (only directions are used), same columns. `gyroscope` (rad/s) optional, same columns.
AlignmentSummary align_to_accelerometer(const Calibration<3>& calibration, const Samples<3>& magnetometer,
                                        const Samples<3>& accelerometer, const Samples<3>* gyroscope,
                                        const AlignmentOptions& options);

// Roll, pitch, yaw (degrees) of R = Rz(yaw) Ry(pitch) Rx(roll).
Vector3 roll_pitch_yaw_deg(const Matrix3& rotation);

// The angle (degrees) between the accelerometer's direction and the calibrated field, per sample: 90 + dip
// for aligned data. Its standard deviation is the dip spread.
std::vector<double> gravity_field_angles_deg(const Calibration<3>& calibration, const Samples<3>& magnetometer,
                                             const Samples<3>& accelerometer);
double standard_deviation(const std::vector<double>& values);

}  // namespace magbench
