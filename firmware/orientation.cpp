#include "magbench/firmware/orientation.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>

namespace magbench {
namespace {

// ArduPilot's enum Rotation, libraries/AP_Math/rotations.h @08b63b03a3f4a52b792765e820b4a416adfec412 (0..41),
// each entry's matrix as Vector3<T>::rotate defines it (vector3.cpp; the names give roll, pitch, yaw of
// from_euler). 42 and 43 (ROLL_45, ROLL_315) are handled by quaternion.cpp @ed6274b1ca8fd3d06e041119d8b079ec6fa6af23
// from_rotation, numbered after PITCH_7 = 41 in later rotations.h. Entry 38 is named for 68 and 293 degrees but
// "is actually roll 90, pitch 68.8, yaw 293.3" (rotations.h comment; vector3.cpp writes that matrix out).
const std::vector<StandardRotation> kArduPilot = {
    {"ROTATION_NONE", 0, 0, 0, 0},
    {"ROTATION_YAW_45", 1, 0, 0, 45},
    {"ROTATION_YAW_90", 2, 0, 0, 90},
    {"ROTATION_YAW_135", 3, 0, 0, 135},
    {"ROTATION_YAW_180", 4, 0, 0, 180},
    {"ROTATION_YAW_225", 5, 0, 0, 225},
    {"ROTATION_YAW_270", 6, 0, 0, 270},
    {"ROTATION_YAW_315", 7, 0, 0, 315},
    {"ROTATION_ROLL_180", 8, 180, 0, 0},
    {"ROTATION_ROLL_180_YAW_45", 9, 180, 0, 45},
    {"ROTATION_ROLL_180_YAW_90", 10, 180, 0, 90},
    {"ROTATION_ROLL_180_YAW_135", 11, 180, 0, 135},
    {"ROTATION_PITCH_180", 12, 0, 180, 0},
    {"ROTATION_ROLL_180_YAW_225", 13, 180, 0, 225},
    {"ROTATION_ROLL_180_YAW_270", 14, 180, 0, 270},
    {"ROTATION_ROLL_180_YAW_315", 15, 180, 0, 315},
    {"ROTATION_ROLL_90", 16, 90, 0, 0},
    {"ROTATION_ROLL_90_YAW_45", 17, 90, 0, 45},
    {"ROTATION_ROLL_90_YAW_90", 18, 90, 0, 90},
    {"ROTATION_ROLL_90_YAW_135", 19, 90, 0, 135},
    {"ROTATION_ROLL_270", 20, 270, 0, 0},
    {"ROTATION_ROLL_270_YAW_45", 21, 270, 0, 45},
    {"ROTATION_ROLL_270_YAW_90", 22, 270, 0, 90},
    {"ROTATION_ROLL_270_YAW_135", 23, 270, 0, 135},
    {"ROTATION_PITCH_90", 24, 0, 90, 0},
    {"ROTATION_PITCH_270", 25, 0, 270, 0},
    {"ROTATION_PITCH_180_YAW_90", 26, 0, 180, 90},
    {"ROTATION_PITCH_180_YAW_270", 27, 0, 180, 270},
    {"ROTATION_ROLL_90_PITCH_90", 28, 90, 90, 0},
    {"ROTATION_ROLL_180_PITCH_90", 29, 180, 90, 0},
    {"ROTATION_ROLL_270_PITCH_90", 30, 270, 90, 0},
    {"ROTATION_ROLL_90_PITCH_180", 31, 90, 180, 0},
    {"ROTATION_ROLL_270_PITCH_180", 32, 270, 180, 0},
    {"ROTATION_ROLL_90_PITCH_270", 33, 90, 270, 0},
    {"ROTATION_ROLL_180_PITCH_270", 34, 180, 270, 0},
    {"ROTATION_ROLL_270_PITCH_270", 35, 270, 270, 0},
    {"ROTATION_ROLL_90_PITCH_180_YAW_90", 36, 90, 180, 90},
    {"ROTATION_ROLL_90_YAW_270", 37, 90, 0, 270},
    {"ROTATION_ROLL_90_PITCH_68_YAW_293", 38, 90, 68.8, 293.3},
    {"ROTATION_PITCH_315", 39, 0, 315, 0},
    {"ROTATION_ROLL_90_PITCH_315", 40, 90, 315, 0},
    {"ROTATION_PITCH_7", 41, 0, 7, 0},
    {"ROTATION_ROLL_45", 42, 45, 0, 0},
    {"ROTATION_ROLL_315", 43, 315, 0, 0},
};

// PX4's enum Rotation and rot_lookup (roll, pitch, yaw in whole degrees), src/lib/conversion/rotation.h
// @019b565433800f9b56cd0fb51dc93777c3a79d56. get_rot_matrix builds the matrix from rot_lookup, so entry 38 is
// 68 and 293 degrees exactly here (PX4's rotate_3f, unused by the magnetometer calibration, writes ArduPilot's
// 68.8 / 293.3 matrix instead).
const std::vector<StandardRotation> kPx4 = {
    {"ROTATION_NONE", 0, 0, 0, 0},
    {"ROTATION_YAW_45", 1, 0, 0, 45},
    {"ROTATION_YAW_90", 2, 0, 0, 90},
    {"ROTATION_YAW_135", 3, 0, 0, 135},
    {"ROTATION_YAW_180", 4, 0, 0, 180},
    {"ROTATION_YAW_225", 5, 0, 0, 225},
    {"ROTATION_YAW_270", 6, 0, 0, 270},
    {"ROTATION_YAW_315", 7, 0, 0, 315},
    {"ROTATION_ROLL_180", 8, 180, 0, 0},
    {"ROTATION_ROLL_180_YAW_45", 9, 180, 0, 45},
    {"ROTATION_ROLL_180_YAW_90", 10, 180, 0, 90},
    {"ROTATION_ROLL_180_YAW_135", 11, 180, 0, 135},
    {"ROTATION_PITCH_180", 12, 0, 180, 0},
    {"ROTATION_ROLL_180_YAW_225", 13, 180, 0, 225},
    {"ROTATION_ROLL_180_YAW_270", 14, 180, 0, 270},
    {"ROTATION_ROLL_180_YAW_315", 15, 180, 0, 315},
    {"ROTATION_ROLL_90", 16, 90, 0, 0},
    {"ROTATION_ROLL_90_YAW_45", 17, 90, 0, 45},
    {"ROTATION_ROLL_90_YAW_90", 18, 90, 0, 90},
    {"ROTATION_ROLL_90_YAW_135", 19, 90, 0, 135},
    {"ROTATION_ROLL_270", 20, 270, 0, 0},
    {"ROTATION_ROLL_270_YAW_45", 21, 270, 0, 45},
    {"ROTATION_ROLL_270_YAW_90", 22, 270, 0, 90},
    {"ROTATION_ROLL_270_YAW_135", 23, 270, 0, 135},
    {"ROTATION_PITCH_90", 24, 0, 90, 0},
    {"ROTATION_PITCH_270", 25, 0, 270, 0},
    {"ROTATION_PITCH_180_YAW_90", 26, 0, 180, 90},
    {"ROTATION_PITCH_180_YAW_270", 27, 0, 180, 270},
    {"ROTATION_ROLL_90_PITCH_90", 28, 90, 90, 0},
    {"ROTATION_ROLL_180_PITCH_90", 29, 180, 90, 0},
    {"ROTATION_ROLL_270_PITCH_90", 30, 270, 90, 0},
    {"ROTATION_ROLL_90_PITCH_180", 31, 90, 180, 0},
    {"ROTATION_ROLL_270_PITCH_180", 32, 270, 180, 0},
    {"ROTATION_ROLL_90_PITCH_270", 33, 90, 270, 0},
    {"ROTATION_ROLL_180_PITCH_270", 34, 180, 270, 0},
    {"ROTATION_ROLL_270_PITCH_270", 35, 270, 270, 0},
    {"ROTATION_ROLL_90_PITCH_180_YAW_90", 36, 90, 180, 90},
    {"ROTATION_ROLL_90_YAW_270", 37, 90, 0, 270},
    {"ROTATION_ROLL_90_PITCH_68_YAW_293", 38, 90, 68, 293},
    {"ROTATION_PITCH_315", 39, 0, 315, 0},
    {"ROTATION_ROLL_90_PITCH_315", 40, 90, 315, 0},
    {"ROTATION_ROLL_270_YAW_180", 41, 270, 0, 180},
    {"ROTATION_ROLL_270_YAW_270", 42, 270, 0, 270},
    {"ROTATION_PITCH_90_YAW_180", 43, 0, 90, 180},
    {"ROTATION_PITCH_9_YAW_180", 44, 0, 9, 180},
    {"ROTATION_PITCH_45", 45, 0, 45, 0},
    {"ROTATION_ROLL_270_YAW_225", 46, 270, 0, 225},
    {"ROTATION_ROLL_270_YAW_315", 47, 270, 0, 315},
};

// cos and sin of an angle in degrees, exact at multiples of 45 degrees (std::cos(pi / 2) is 6e-17, not 0, and
// would leave every standard rotation a rounding error away from itself).
double cos_deg(double degrees);
double sin_deg(double degrees) { return cos_deg(degrees - 90.0); }
double cos_deg(double degrees) {
  double d = std::fmod(degrees, 360.0);
  if (d < 0.0) d += 360.0;
  const double eighths = d / 45.0;
  if (eighths == std::floor(eighths)) {
    static constexpr double kHalfSqrt2 = 0.70710678118654752440;
    static constexpr double kTable[8] = {1.0, kHalfSqrt2, 0.0, -kHalfSqrt2, -1.0, -kHalfSqrt2, 0.0, kHalfSqrt2};
    return kTable[static_cast<int>(eighths)];
  }
  return std::cos(deg_to_rad(d));
}

}  // namespace

const char* firmware_name(Firmware firmware) { return firmware == Firmware::kArduPilot ? "ardupilot" : "px4"; }

const char* orientation_parameter(Firmware firmware) {
  return firmware == Firmware::kArduPilot ? "COMPASS_ORIENT" : "CAL_MAG0_ROT";
}

const std::vector<StandardRotation>& standard_rotations(Firmware firmware) {
  return firmware == Firmware::kArduPilot ? kArduPilot : kPx4;
}

Matrix3 rotation_from_euler_deg(double roll_deg, double pitch_deg, double yaw_deg) {
  const double cr = cos_deg(roll_deg), sr = sin_deg(roll_deg);
  const double cp = cos_deg(pitch_deg), sp = sin_deg(pitch_deg);
  const double cy = cos_deg(yaw_deg), sy = sin_deg(yaw_deg);
  Matrix3 rx, ry, rz;
  rx << 1, 0, 0, 0, cr, -sr, 0, sr, cr;
  ry << cp, 0, sp, 0, 1, 0, -sp, 0, cp;
  rz << cy, -sy, 0, sy, cy, 0, 0, 0, 1;
  return rz * ry * rx;
}

Matrix3 rotation_matrix(const StandardRotation& rotation) {
  return rotation_from_euler_deg(rotation.roll_deg, rotation.pitch_deg, rotation.yaw_deg);
}

double rotation_angle_deg(const Matrix3& rotation) {
  // 2 sin(theta) axis = vee(E - E^T), 2 cos(theta) = trace E - 1.
  const Matrix3 skew = rotation - rotation.transpose();
  const double twice_sin = Vector3(skew(2, 1), skew(0, 2), skew(1, 0)).norm();
  const double twice_cos = rotation.trace() - 1.0;
  return rad_to_deg(std::atan2(twice_sin, twice_cos));
}

PolarFactors polar_decomposition(const Matrix3& a) {
  const Eigen::JacobiSVD<Matrix3> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3 u = svd.matrixU();
  Vector3 d = svd.singularValues();
  if ((u * svd.matrixV().transpose()).determinant() < 0.0) {
    u.col(2) = -u.col(2);
    d(2) = -d(2);
  }
  const Matrix3& v = svd.matrixV();
  const Matrix3 s = v * d.asDiagonal() * v.transpose();
  return {u * v.transpose(), 0.5 * (s + s.transpose())};
}

MountOrientation nearest_standard_rotation(const Matrix3& sensor_to_body, Firmware firmware) {
  if (!sensor_to_body.allFinite() ||
      (sensor_to_body.transpose() * sensor_to_body - Matrix3::Identity()).norm() > 1e-6 ||
      sensor_to_body.determinant() < 0.0) {
    throw InputError(
        fmt::format("the alignment is not a rotation (orthonormal, determinant +1): no {} mount orientation "
                    "describes it",
                    firmware == Firmware::kArduPilot ? "ArduPilot" : "PX4"));
  }
  MountOrientation best;
  best.firmware = firmware;
  best.residual_deg = 1e300;
  for (const StandardRotation& entry : standard_rotations(firmware)) {
    const Matrix3 standard = rotation_matrix(entry);
    const Matrix3 residual = sensor_to_body * standard.transpose();
    const double angle = rotation_angle_deg(residual);
    // Strictly smaller by more than rounding: a rotation listed twice keeps its lower number.
    if (angle < best.residual_deg - 1e-9) {
      best.name = entry.name;
      best.number = entry.number;
      best.standard = standard;
      best.residual = residual;
      best.residual_deg = angle;
    }
  }
  return best;
}

std::string mount_orientation_warning(const MountOrientation& orientation) {
  if (!orientation.warning()) return "";
  return fmt::format(
      "the magnetometer is mounted {:.1f} degrees from the nearest {} standard rotation ({} = {}, {}): a "
      "mount no standard rotation describes (more than {} degrees)",
      orientation.residual_deg, orientation.firmware == Firmware::kArduPilot ? "ArduPilot" : "PX4",
      orientation_parameter(orientation.firmware), orientation.number, orientation.name, kMountResidualWarningDeg);
}

nlohmann::json mount_orientation_json(const Matrix3& sensor_to_body) {
  nlohmann::json out = nlohmann::json::object();
  for (const Firmware firmware : {Firmware::kArduPilot, Firmware::kPx4}) {
    const MountOrientation o = nearest_standard_rotation(sensor_to_body, firmware);
    out[firmware_name(firmware)] = {{"parameter", orientation_parameter(firmware)},
                                    {"name", o.name},
                                    {"number", o.number},
                                    {"residual_deg", o.residual_deg},
                                    {"warning", o.warning()}};
  }
  return out;
}

}  // namespace magbench
