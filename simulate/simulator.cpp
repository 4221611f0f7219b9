#include "simulate/simulator.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "simulate/random.hpp"

namespace magbench {
namespace {

// Rotation taking +z to `axis` (unit), used to place a cap around an arbitrary axis.
Matrix3 rotation_from_z(const Vector3& axis) {
  return Eigen::Quaterniond::FromTwoVectors(Vector3::UnitZ(), axis).toRotationMatrix();
}

Samples<3> body_fields(const Scenario& s, Random& rng, std::vector<double>& time_s) {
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
      Vector3 omega(rng.normal(), rng.normal(), rng.normal());
      omega *= axis_sigma;
      Eigen::Quaterniond attitude = Eigen::Quaterniond::Identity();  // body to world
      time_s.resize(static_cast<std::size_t>(s.samples));
      for (int i = 0; i < s.samples; ++i) {
        time_s[static_cast<std::size_t>(i)] = i * dt;
        body.col(i) = attitude.conjugate() * world;
        const double angle = omega.norm() * dt;
        if (angle > 0.0) attitude = (attitude * Eigen::Quaterniond(Eigen::AngleAxisd(angle, omega.normalized()))).normalized();
        for (int j = 0; j < 3; ++j) omega(j) = keep * omega(j) + innovation * rng.normal();
      }
      break;
    }
  }
  return body;
}

}  // namespace

Recording simulate(const Scenario& s) {
  Random rng(s.seed);
  Recording rec;
  rec.body_field = body_fields(s, rng, rec.time_s);

  const SensorErrorModel sensor = s.effective_sensor();
  rec.truth.distortion_matrix = sensor.distortion_matrix();
  rec.truth.offset = sensor.total_offset();
  rec.truth.field_vector = s.field_vector;

  rec.raw = (rec.truth.distortion_matrix * rec.body_field).colwise() + rec.truth.offset;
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
    rec.raw.col(i) += rng.uniform(s.outlier_min, s.outlier_max) * rng.unit_vector();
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
