// Mount orientation: the nearest of ArduPilot's and PX4's standard sensor rotations to a measured alignment.
//
// Convention (docs/orientation.md): a rotation P of either firmware maps a vector in the sensor frame into the
// body frame, v_body = P v_sensor, and every entry named ROLL_a_PITCH_b_YAW_c is
//     P = Rz(c) Ry(b) Rx(a)      (roll applied first, then pitch, then yaw; angles in degrees; active rotations)
// which is what both firmwares compute:
//   ArduPilot: Vector3<T>::rotate(enum Rotation) turns the reading into the body frame; its matrix is
//     Matrix3<T>::from_rotation (rotate e_x, e_y, e_z, transpose: column j is P e_j), and from_euler(roll, pitch,
//     yaw) is Rz Ry Rx (libraries/AP_Math/vector3.cpp, matrix3.cpp @afb9280, rotations.h @08b63b0).
//   PX4: get_rot_matrix(rot) = Dcmf(Eulerf(roll, pitch, yaw)) of the rot_lookup entry, Dcm(Euler) = Rz Ry Rx
//     (src/lib/conversion/rotation.h @019b565, rotation.cpp @495b129), applied after the calibration:
//     body = P * S * (raw - offset) (src/lib/sensor_calibration/Magnetometer.hpp @033e9ce, Correct()).
//
// The alignment estimated with an accelerometer is R, the rotation from the calibrated magnetometer frame into
// the body (accelerometer) frame: body = R W (raw - offset). Its nearest standard rotation P is the one with
// the smallest angle of the residual E = R P^T (so R = E P: the standard rotation, then the residual in the
// body frame). The residual's angle is the same in the sensor frame (P^T E P), so it does not depend on that
// choice. Ties (ArduPilot and PX4 both list a few rotations twice, e.g. ROLL_180_YAW_90 = PITCH_180_YAW_270)
// go to the lower number.
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "magbench/models/types.hpp"

namespace magbench {

enum class Firmware { kArduPilot, kPx4 };

const char* firmware_name(Firmware firmware);          // "ardupilot", "px4"
const char* orientation_parameter(Firmware firmware);  // "COMPASS_ORIENT", "CAL_MAG0_ROT"

// A residual beyond the nearest standard rotation larger than this is a mount no standard rotation describes.
inline constexpr double kMountResidualWarningDeg = 3.0;

struct StandardRotation {
  const char* name;  // the firmware's enumerator, e.g. "ROTATION_YAW_90"
  int number;        // its value, the parameter's value
  double roll_deg;   // the angles the firmware defines it by (P = Rz(yaw) Ry(pitch) Rx(roll))
  double pitch_deg;
  double yaw_deg;
};

// Every standard rotation of the firmware, in enumeration order. Excluded: ROTATION_MAX and ArduPilot's
// ROTATION_CUSTOM* (100 and up), whose matrix is a user parameter, not a definition.
const std::vector<StandardRotation>& standard_rotations(Firmware firmware);

// P of an entry, sensor -> body, from its angles (multiples of 45 degrees exactly, no rounding of cos 90).
Matrix3 rotation_matrix(const StandardRotation& rotation);
// Rz(yaw) Ry(pitch) Rx(roll), angles in degrees.
Matrix3 rotation_from_euler_deg(double roll_deg, double pitch_deg, double yaw_deg);
// The angle of a rotation matrix in degrees, in [0, 180] (atan2 form: exact near 0 and 180).
double rotation_angle_deg(const Matrix3& rotation);

struct MountOrientation {
  Firmware firmware = Firmware::kArduPilot;
  std::string name;                        // e.g. "ROTATION_YAW_270"
  int number = 0;                          // the COMPASS_ORIENT / CAL_MAG0_ROT value
  Matrix3 standard = Matrix3::Identity();  // P, sensor -> body
  Matrix3 residual = Matrix3::Identity();  // E = R P^T, in the body frame: R = E P
  double residual_deg = 0.0;               // the angle of E
  bool warning() const { return residual_deg > kMountResidualWarningDeg; }
};

// The standard rotation of `firmware` nearest to `sensor_to_body` (R above). Throws InputError when R is not a
// rotation (|R^T R - I| > 1e-6 or det R < 0): a reflection or a non-orthogonal matrix has no mount orientation.
MountOrientation nearest_standard_rotation(const Matrix3& sensor_to_body, Firmware firmware);

// A = R S with R a rotation and S symmetric positive semi-definite (from the SVD A = U D V^T: R = U V^T, S = V D V^T,
// the sign of the last singular pair flipped when det A < 0 would make U V^T a reflection, so R stays a rotation).
// Splits a body-frame calibration matrix into the alignment R and the magnetometer-frame W of ExportAlignment.
struct PolarFactors {
  Matrix3 rotation;
  Matrix3 symmetric;
};
PolarFactors polar_decomposition(const Matrix3& a);

// For calibrate's JSON: {"ardupilot": {...}, "px4": {...}}, each {"parameter", "name", "number",
// "residual_deg", "warning"} (warning: residual_deg > 3).
nlohmann::json mount_orientation_json(const Matrix3& sensor_to_body);

// The sentence a user reads when warning() holds (empty otherwise), naming the firmware, the nearest rotation and
// the residual.
std::string mount_orientation_warning(const MountOrientation& orientation);

}  // namespace magbench
