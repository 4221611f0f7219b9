#include "magbench/simulate/simulator.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "magbench/simulate/random.hpp"

namespace magbench {
namespace {

// Rotation taking +z to `axis` (unit), used to place a cap around an arbitrary axis.
Matrix3 rotation_from_z(const Vector3& axis) {
  return Eigen::Quaterniond::FromTwoVectors(Vector3::UnitZ(), axis).toRotationMatrix();
}

// The attitudes (body to world) of a time-series pattern are kept in `attitudes` for the IMU.
Samples<3> body_fields(const Scenario& s, Random& rng, std::vector<double>& time_s,
                       std::vector<Eigen::Quaterniond>& attitudes) {
  const Vector3& world = s.field_vector;
  const double field = s.field_norm();
  Samples<3> body(3, s.samples);
  switch (s.pattern) {
    case SamplingPattern::kUniform:
      for (int i = 0; i < s.samples; ++i) body.col(i) = field * rng.unit_vector();
      break;
    case SamplingPattern::kCap: {
      // Field directions uniform over the cap: cos(theta) uniform in [cos(half angle), 1].
      const Matrix3 to_axis = rotation_from_z(s.cap_axis.normalized());
      const double lowest = std::cos(deg_to_rad(s.cap_half_angle_deg));
      for (int i = 0; i < s.samples; ++i) {
        const double z = rng.uniform(lowest, 1.0);
        const double azimuth = rng.uniform(0.0, 2.0 * kPi);
        const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
        body.col(i) = field * (to_axis * Vector3(r * std::cos(azimuth), r * std::sin(azimuth), z));
      }
      break;
    }
    case SamplingPattern::kPlanar: {
      // Body-to-world R = Rz(yaw) Ry(pitch) Rx(roll); the sensor sees R^T B.
      const double wobble = deg_to_rad(s.tilt_wobble_deg);
      for (int i = 0; i < s.samples; ++i) {
        const double yaw = rng.uniform(0.0, 2.0 * kPi);
        const double pitch = rng.uniform(-wobble, wobble);
        const double roll = rng.uniform(-wobble, wobble);
        const Matrix3 r = (Eigen::AngleAxisd(yaw, Vector3::UnitZ()) * Eigen::AngleAxisd(pitch, Vector3::UnitY()) *
                           Eigen::AngleAxisd(roll, Vector3::UnitX()))
                              .toRotationMatrix();
        body.col(i) = r.transpose() * world;
      }
      break;
    }
    case SamplingPattern::kTumble: {
      // Angular velocity (body frame) as an Ornstein-Uhlenbeck process with a 1 s correlation time and
      // an RMS rate of angular_rate_dps, integrated exactly over each step: a hand's smooth tumble.
      const double dt = 1.0 / s.sample_rate_hz;
      const double keep = std::exp(-dt / 1.0);
      const double axis_sigma = deg_to_rad(s.angular_rate_dps) / std::sqrt(3.0);
      const double innovation = axis_sigma * std::sqrt(1.0 - keep * keep);
      // One draw per declarator: the order in which a call's arguments are evaluated is unspecified (gcc and
      // clang differ), and a scenario must give the same bytes whatever the compiler. z, y, x: the order of
      // the committed results.
      const double omega_z = rng.normal(), omega_y = rng.normal(), omega_x = rng.normal();
      Vector3 omega(omega_x, omega_y, omega_z);
      omega *= axis_sigma;
      Eigen::Quaterniond attitude = Eigen::Quaterniond::Identity();  // body to world
      time_s.resize(static_cast<std::size_t>(s.samples));
      for (int i = 0; i < s.samples; ++i) {
        time_s[static_cast<std::size_t>(i)] = i * dt;
        attitudes.push_back(attitude);
        body.col(i) = attitude.conjugate() * world;
        const double angle = omega.norm() * dt;
        if (angle > 0.0)
          attitude = (attitude * Eigen::Quaterniond(Eigen::AngleAxisd(angle, omega.normalized()))).normalized();
        for (int j = 0; j < 3; ++j) omega(j) = keep * omega(j) + innovation * rng.normal();
      }
      break;
    }
    case SamplingPattern::kYawTilt: {
      // Yaw at a constant rate; roll and pitch swing by +-tilt_wobble_deg with incommensurate periods (7.3 s
      // and 11.1 s), as a vehicle turning on uneven ground. No random numbers: the stream stays untouched.
      const double dt = 1.0 / s.sample_rate_hz;
      const double rate = deg_to_rad(s.angular_rate_dps);
      const double tilt = deg_to_rad(s.tilt_wobble_deg);
      time_s.resize(static_cast<std::size_t>(s.samples));
      for (int i = 0; i < s.samples; ++i) {
        const double t = i * dt;
        time_s[static_cast<std::size_t>(i)] = t;
        const double roll = tilt * std::sin(2.0 * kPi * t / 7.3);
        const double pitch = tilt * std::sin(2.0 * kPi * t / 11.1 + 1.0);
        const Eigen::Quaterniond attitude = Eigen::AngleAxisd(rate * t, Vector3::UnitZ()) *
                                            Eigen::AngleAxisd(pitch, Vector3::UnitY()) *
                                            Eigen::AngleAxisd(roll, Vector3::UnitX());
        attitudes.push_back(attitude);
        body.col(i) = attitude.conjugate() * world;
      }
      break;
    }
  }
  return body;
}

// Accelerometer and gyroscope readings along the attitudes, from their own random stream (seeded from the
// scenario's seed), so the magnetometer's readings are those of the same scenario without an IMU, rotated.
void simulate_imu(const Scenario& s, const std::vector<Eigen::Quaterniond>& attitudes, Recording& rec) {
  const ImuModel& imu = s.imu;
  Random rng(s.seed ^ 0x5DEECE66DULL);
  const Eigen::Index n = static_cast<Eigen::Index>(attitudes.size());
  const double dt = 1.0 / s.sample_rate_hz;
  const Vector3 specific_force_world(0.0, 0.0, -imu.gravity);  // at rest: up, north-east-down frame
  rec.accel.resize(3, n);
  rec.gyro.resize(3, n);
  rec.up.resize(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Quaterniond& q = attitudes[static_cast<std::size_t>(i)];
    const Vector3 f = q.conjugate() * specific_force_world;
    rec.up.col(i) = f.normalized();
    rec.accel.col(i) = imu.accel_scale.cwiseProduct(f) + imu.accel_bias;
    // The body rate over the step to the next sample (the last repeats the one before it).
    const Eigen::Index from = i + 1 < n ? i : std::max<Eigen::Index>(i - 1, 0);
    const Eigen::Index to = std::min<Eigen::Index>(from + 1, n - 1);
    const Eigen::AngleAxisd step(attitudes[static_cast<std::size_t>(from)].conjugate() *
                                 attitudes[static_cast<std::size_t>(to)]);
    rec.gyro.col(i) = step.axis() * step.angle() / dt + imu.gyro_bias;
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int j = 0; j < 3; ++j) rec.accel(j, i) += imu.accel_noise * rng.normal();
    for (int j = 0; j < 3; ++j) rec.gyro(j, i) += imu.gyro_noise * rng.normal();
  }
}

}  // namespace

Recording simulate(const Scenario& s) {
  Random rng(s.seed);
  Recording rec;
  std::vector<Eigen::Quaterniond> attitudes;
  rec.body_field = body_fields(s, rng, rec.time_s, attitudes);
  if (s.imu.enabled) {
    simulate_imu(s, attitudes, rec);
    // The magnetometer's axes: v_m = M^T v_b.
    rec.body_field = s.imu.misalignment().transpose() * rec.body_field;
    rec.truth.alignment = s.imu.misalignment();
  }

  const SensorErrorModel sensor = s.effective_sensor();
  rec.truth.distortion_matrix = sensor.distortion_matrix();
  rec.truth.offset = sensor.total_offset();
  rec.truth.field_vector = s.field_vector;

  rec.raw = rec.truth.noise_free_readings(rec.body_field);
  if (s.drift_offset > 0.0 && s.samples > 1) {
    const Vector3 step = s.drift_offset * s.drift_direction.normalized();
    for (Eigen::Index i = 0; i < rec.raw.cols(); ++i) {
      rec.raw.col(i) += (static_cast<double>(i) / static_cast<double>(s.samples - 1) - 0.5) * step;
    }
  }
  if (s.noise_sigma > 0.0) {
    for (Eigen::Index i = 0; i < rec.raw.cols(); ++i) {
      for (int j = 0; j < 3; ++j) rec.raw(j, i) += s.noise_sigma * rng.normal();
    }
  }

  // Gross errors on an exact share of the samples, chosen by a partial Fisher-Yates shuffle.
  const int outliers = static_cast<int>(std::lround(s.outlier_fraction * s.samples));
  std::vector<int> order(static_cast<std::size_t>(s.samples));
  std::iota(order.begin(), order.end(), 0);
  for (int k = 0; k < outliers; ++k) {
    const auto pick = k + static_cast<int>(rng.below(static_cast<std::uint64_t>(s.samples - k)));
    std::swap(order[static_cast<std::size_t>(k)], order[static_cast<std::size_t>(pick)]);
    const int i = order[static_cast<std::size_t>(k)];
    // Direction, then size, in separate statements (the operands' order is unspecified; see body_fields).
    const Vector3 outlier_direction = rng.unit_vector();
    const double outlier_size = rng.uniform(s.outlier_min, s.outlier_max);
    rec.raw.col(i) += outlier_size * outlier_direction;
    rec.outlier_indices.push_back(i);
  }
  std::sort(rec.outlier_indices.begin(), rec.outlier_indices.end());

  if (s.quantisation_step > 0.0) {
    rec.raw = (rec.raw / s.quantisation_step).array().round().matrix() * s.quantisation_step;
  }
  if (s.saturation > 0.0) rec.raw = rec.raw.cwiseMax(-s.saturation).cwiseMin(s.saturation);
  return rec;
}

}  // namespace magbench
