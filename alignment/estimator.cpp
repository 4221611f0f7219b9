#include "magbench/alignment/estimator.hpp"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "magbench/models/statistics.hpp"

namespace magbench {
namespace {

// The rotation part of a 3x3 matrix: U V^T, with the sign of the last singular direction chosen for det +1.
Matrix3 polar_rotation(const Matrix3& a) {
  const Eigen::JacobiSVD<Matrix3> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3 fix = Matrix3::Identity();
  fix(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  return svd.matrixU() * fix * svd.matrixV().transpose();
}

double rms(const std::vector<double>& values) {
  double sum = 0.0;
  for (const double v : values) sum += v * v;
  return values.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(values.size()));
}

// The closed form of docs/alignment.md section 2: u_k^T A n_k - s = 0 for z = (vec A, s), the smallest
// right singular vector of the stacked rows (kron(n_k, u_k)^T, -1); then A = k R, R = polar(A) with det +1.
struct ClosedForm {
  Matrix3 rotation = Matrix3::Identity();
  double dot = 0.0;           // s = -sin(dip)
  double conditioning = 0.0;  // second smallest over largest eigenvalue of H^T H
};

ClosedForm closed_form(const Samples<3>& directions, const Samples<3>& up) {
  using Matrix10 = Eigen::Matrix<double, 10, 10>;
  using Vector10 = Eigen::Matrix<double, 10, 1>;
  Matrix10 normal = Matrix10::Zero();
  for (Eigen::Index k = 0; k < directions.cols(); ++k) {
    Vector10 row;
    for (int j = 0; j < 3; ++j) {
      for (int i = 0; i < 3; ++i) row(i + 3 * j) = up(i, k) * directions(j, k);  // vec(A) column by column
    }
    row(9) = -1.0;
    normal.noalias() += row * row.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Matrix10> eig(normal);
  const Vector10 z = eig.eigenvectors().col(0);
  const Matrix3 a = Eigen::Map<const Matrix3>(z.data());
  ClosedForm result;
  result.conditioning = eig.eigenvalues()(1) / eig.eigenvalues()(9);
  const double sign = a.determinant() < 0.0 ? -1.0 : 1.0;
  const Eigen::JacobiSVD<Matrix3> svd(a);
  const double k = sign * svd.singularValues().mean();
  result.rotation = polar_rotation(sign * a);
  result.dot = z(9) / k;
  return result;
}

// Residuals in normalised coordinates (docs/alignment.md section 3): y' = (y - c) / r0, W' = W r0 / F, so the
// corrected magnitude is about 1. W' row-major.
struct MagnitudeResidual {
  Vector3 y;
  double inverse_sigma;
  template <typename T>
  bool operator()(const T* w, const T* o, T* r) const {
    T x[3];
    for (int i = 0; i < 3; ++i) {
      x[i] = T(0.0);
      for (int j = 0; j < 3; ++j) x[i] += w[3 * i + j] * (T(y(j)) - o[j]);
    }
    r[0] = (ceres::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) - T(1.0)) * T(inverse_sigma);
    return true;
  }
};

struct DotResidual {
  Vector3 y;
  Vector3 up;
  double inverse_sigma;
  template <typename T>
  bool operator()(const T* w, const T* o, const T* dip, T* r) const {
    T x[3];
    for (int i = 0; i < 3; ++i) {
      x[i] = T(0.0);
      for (int j = 0; j < 3; ++j) x[i] += w[3 * i + j] * (T(y(j)) - o[j]);
    }
    const T norm = ceres::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    r[0] = ((T(up(0)) * x[0] + T(up(1)) * x[1] + T(up(2)) * x[2]) / norm + ceres::sin(dip[0])) * T(inverse_sigma);
    return true;
  }
};

// The field is constant in the world (docs/alignment.md section 10): the body turns by exp([omega dt]x) between
// samples k and k+1 (the gyroscope's rate over the step, less its bias), so a world-fixed vector seen in the body
// turns by the inverse: m_{k+1} = exp(-[(omega - bias) dt]x) m_k, m = W'(y' - o'). Three residuals per pair, in
// the sensor's (normalised raw) units, W'^-1 (m_{k+1} - E m_k) = (y_{k+1} - o') - W'^-1 E W' (y_k - o'): there the
// noise is e_{k+1} - W'^-1 E W' e_k, about the same whatever W' (E is near I), where in calibrated units it would be
// W' e_{k+1} - E W' e_k, whose size grows with W' and would pull W' down along the axes the magnitude holds weakly
// (an errors-in-variables bias, measured: it made yaw_tilt worse).
struct ConstantFieldResidual {
  Vector3 y0, y1;
  Vector3 rate;  // rad/s
  double dt;
  double inverse_sigma;
  template <typename T>
  bool operator()(const T* w, const T* o, const T* bias, T* r) const {
    T m0[3], m1[3], turn[3], turned[3];
    for (int i = 0; i < 3; ++i) {
      m0[i] = m1[i] = T(0.0);
      for (int j = 0; j < 3; ++j) {
        m0[i] += w[3 * i + j] * (T(y0(j)) - o[j]);
        m1[i] += w[3 * i + j] * (T(y1(j)) - o[j]);
      }
      turn[i] = -(T(rate(i)) - bias[i]) * T(dt);
    }
    ceres::AngleAxisRotatePoint(turn, m0, turned);
    T d[3];
    for (int i = 0; i < 3; ++i) d[i] = m1[i] - turned[i];
    // W'^-1 d by the adjugate (W' row-major): inverse = adj(W') / det(W').
    const T a00 = w[4] * w[8] - w[5] * w[7], a01 = w[2] * w[7] - w[1] * w[8], a02 = w[1] * w[5] - w[2] * w[4];
    const T a10 = w[5] * w[6] - w[3] * w[8], a11 = w[0] * w[8] - w[2] * w[6], a12 = w[2] * w[3] - w[0] * w[5];
    const T a20 = w[3] * w[7] - w[4] * w[6], a21 = w[1] * w[6] - w[0] * w[7], a22 = w[0] * w[4] - w[1] * w[3];
    const T det = w[0] * a00 + w[1] * a10 + w[2] * a20;
    r[0] = (a00 * d[0] + a01 * d[1] + a02 * d[2]) / det * T(inverse_sigma);
    r[1] = (a10 * d[0] + a11 * d[1] + a12 * d[2]) / det * T(inverse_sigma);
    r[2] = (a20 * d[0] + a21 * d[1] + a22 * d[2]) / det * T(inverse_sigma);
    return true;
  }
};

using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// The constraint's pairs: positions p, p + 1 in the used samples that are consecutive samples of the recording.
struct GyroPair {
  Eigen::Index first;  // position in the used samples
  Vector3 rate;
};

double constant_field_rms(const RowMatrix3& w, const Vector3& o, const Vector3& bias, const Samples<3>& y,
                          const std::vector<GyroPair>& pairs, double dt) {
  std::vector<double> r;
  for (const GyroPair& pair : pairs) {
    const Vector3 m0 = w * (y.col(pair.first) - o), m1 = w * (y.col(pair.first + 1) - o);
    const Vector3 turn = -(pair.rate - bias) * dt;
    const Vector3 turned = turn.norm() > 0.0 ? Eigen::AngleAxisd(turn.norm(), turn.normalized()) * m0 : m0;
    const Vector3 d = Matrix3(w).inverse() * (m1 - turned);  // in the sensor's units, as the residual
    for (int i = 0; i < 3; ++i) r.push_back(d(i));
  }
  return rms(r);
}

struct Residuals {
  std::vector<double> magnitude, dot;
};

Residuals residuals_at(const RowMatrix3& w, const Vector3& o, double dip, const Samples<3>& y, const Samples<3>& up) {
  Residuals r;
  for (Eigen::Index k = 0; k < y.cols(); ++k) {
    const Vector3 x = w * (y.col(k) - o);
    r.magnitude.push_back(x.norm() - 1.0);
    r.dot.push_back(up.col(k).dot(x) / x.norm() + std::sin(dip));
  }
  return r;
}

}  // namespace

double standard_deviation(const std::vector<double>& values) {
  if (values.size() < 2) return 0.0;
  double mean = 0.0;
  for (const double v : values) mean += v;
  mean /= static_cast<double>(values.size());
  double sum = 0.0;
  for (const double v : values) sum += (v - mean) * (v - mean);
  return std::sqrt(sum / static_cast<double>(values.size() - 1));
}

Vector3 roll_pitch_yaw_deg(const Matrix3& r) {
  const double pitch = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
  return Vector3(rad_to_deg(std::atan2(r(2, 1), r(2, 2))), rad_to_deg(pitch), rad_to_deg(std::atan2(r(1, 0), r(0, 0))));
}

std::vector<double> gravity_field_angles_deg(const Calibration<3>& calibration, const Samples<3>& magnetometer,
                                             const Samples<3>& accelerometer) {
  std::vector<double> angles;
  const Samples<3> corrected = calibration.apply(magnetometer);
  for (Eigen::Index k = 0; k < corrected.cols(); ++k) {
    const double c = corrected.col(k).normalized().dot(accelerometer.col(k).normalized());
    angles.push_back(rad_to_deg(std::acos(std::clamp(c, -1.0, 1.0))));
  }
  return angles;
}

std::string AlignmentSummary::BriefReport() const {
  if (!ok) return "alignment failed: " + message;
  return fmt::format(
      "alignment: roll {:.3f} pitch {:.3f} yaw {:.3f} deg (sigma {:.2g} {:.2g} {:.2g}), inclination "
      "{:.3f} deg, {} samples used ({} dropped: {} accelerating, {} turning), dip spread {:.3g} deg",
      roll_pitch_yaw_deg(0), roll_pitch_yaw_deg(1), roll_pitch_yaw_deg(2), sigma_deg(0), sigma_deg(1), sigma_deg(2),
      inclination_deg, samples_used, dropped_accel + dropped_gyro, dropped_accel, dropped_gyro, dip_spread_deg);
}

AlignmentSummary align_to_accelerometer(const Calibration<3>& calibration, const Samples<3>& magnetometer,
                                        const Samples<3>& accelerometer, const Samples<3>* gyroscope,
                                        const AlignmentOptions& options) {
  AlignmentSummary out;
  const Eigen::Index n = magnetometer.cols();
  if (accelerometer.cols() != n || (gyroscope && gyroscope->cols() != n)) {
    out.degenerate = true;
    out.message = "the accelerometer (and gyroscope) must have one reading per magnetometer sample";
    return out;
  }
  // Static samples only (docs/alignment.md section 4).
  std::vector<double> norms(static_cast<std::size_t>(n));
  for (Eigen::Index k = 0; k < n; ++k) norms[static_cast<std::size_t>(k)] = accelerometer.col(k).norm();
  const double typical = n > 0 ? median_high(norms) : 0.0;
  if (!(typical > 0.0)) {
    out.degenerate = true;
    out.message = "the accelerometer reads zero: it cannot give the vertical";
    return out;
  }
  for (Eigen::Index k = 0; k < n; ++k) {
    if (std::abs(norms[static_cast<std::size_t>(k)] - typical) > options.accel_tolerance * typical) {
      ++out.dropped_accel;
    } else if (gyroscope && gyroscope->col(k).norm() > options.max_rate_rad_s) {
      ++out.dropped_gyro;
    } else {
      out.used_indices.push_back(static_cast<int>(k));
    }
  }
  out.samples_used = static_cast<int>(out.used_indices.size());
  constexpr int kFewestSamples = 20;
  if (out.samples_used < kFewestSamples) {
    out.degenerate = true;
    out.message =
        fmt::format("only {} samples are static (|a| within {:g} % of its median{}): at least {} are needed",
                    out.samples_used, 100.0 * options.accel_tolerance,
                    gyroscope ? fmt::format(", rate below {:g} rad/s", options.max_rate_rad_s) : "", kFewestSamples);
    return out;
  }

  // Normalised coordinates: y' = (y - o0) / r0 with r0 the RMS radius about the magnitude fit's offset.
  const Samples<3> y_all = magnetometer(Eigen::all, out.used_indices);
  Samples<3> up = accelerometer(Eigen::all, out.used_indices);
  up.colwise().normalize();
  const Vector3 o0 = calibration.offset;
  const double r0 = std::sqrt((y_all.colwise() - o0).colwise().squaredNorm().mean());
  const Samples<3> y = (y_all.colwise() - o0) / r0;
  const double field = calibration.field_norm;
  const Matrix3 w_mag = calibration.compensation_matrix * r0 / field;

  Samples<3> directions = w_mag * y;
  directions.colwise().normalize();
  const ClosedForm start = closed_form(directions, up);
  if (!(start.conditioning > 1e-8)) {
    out.degenerate = true;
    out.message = fmt::format(
        "the attitudes do not determine the rotation (conditioning {:.2g}): the gravity "
        "directions must span at least two axes; tilt the sensor as well as turning it",
        start.conditioning);
    return out;
  }
  out.start_alignment = start.rotation;
  out.start_inclination_deg = rad_to_deg(std::asin(std::clamp(-start.dot, -1.0, 1.0)));

  RowMatrix3 w = start.rotation * w_mag;
  Vector3 o = Vector3::Zero();
  double dip = deg_to_rad(out.start_inclination_deg);
  Residuals r = residuals_at(w, o, dip, y, up);
  double sigma_magnitude = std::max(rms(r.magnitude), 1e-12), sigma_dot = std::max(rms(r.dot), 1e-12);
  std::vector<GyroPair> pairs;
  const double dt = options.gyro_constraint_period_s;
  if (gyroscope && dt > 0.0) {
    for (std::size_t p = 0; p + 1 < out.used_indices.size(); ++p) {
      if (out.used_indices[p + 1] == out.used_indices[p] + 1) {
        pairs.push_back({static_cast<Eigen::Index>(p), gyroscope->col(out.used_indices[p])});
      }
    }
  }
  Vector3 bias = Vector3::Zero();
  double sigma_gyro = std::max(constant_field_rms(w, o, bias, y, pairs, dt), 1e-12);
  out.gyro_pairs = static_cast<int>(pairs.size());

  ceres::Problem::Options problem_options;
  std::optional<ceres::Problem> problem;
  for (int pass = 0; options.refine && pass < 2; ++pass) {
    // Weights from the residuals of the point before this pass (docs/alignment.md section 3).
    problem.emplace(problem_options);
    for (Eigen::Index k = 0; k < y.cols(); ++k) {
      problem->AddResidualBlock(new ceres::AutoDiffCostFunction<MagnitudeResidual, 1, 9, 3>(
                                    new MagnitudeResidual{y.col(k), 1.0 / sigma_magnitude}),
                                nullptr, w.data(), o.data());
      problem->AddResidualBlock(new ceres::AutoDiffCostFunction<DotResidual, 1, 9, 3, 1>(
                                    new DotResidual{y.col(k), up.col(k), 1.0 / sigma_dot}),
                                nullptr, w.data(), o.data(), &dip);
    }
    for (const GyroPair& pair : pairs) {
      problem->AddResidualBlock(
          new ceres::AutoDiffCostFunction<ConstantFieldResidual, 3, 9, 3, 3>(
              new ConstantFieldResidual{y.col(pair.first), y.col(pair.first + 1), pair.rate, dt, 1.0 / sigma_gyro}),
          nullptr, w.data(), o.data(), bias.data());
    }
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_QR;
    solver_options.max_num_iterations = options.max_iterations;
    solver_options.num_threads = 1;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &*problem, &summary);
    out.ceres_report = summary.BriefReport();
    if (!summary.IsSolutionUsable()) {
      out.message = "the joint refinement failed: " + out.ceres_report;
      return out;
    }
    r = residuals_at(w, o, dip, y, up);
    sigma_magnitude = std::max(rms(r.magnitude), 1e-12);
    sigma_dot = std::max(rms(r.dot), 1e-12);
    sigma_gyro = std::max(constant_field_rms(w, o, bias, y, pairs, dt), 1e-12);
  }
  out.magnitude_sigma = sigma_magnitude * field;
  out.gyro_bias = bias;
  out.gyro_sigma = pairs.empty() ? 0.0 : sigma_gyro * field;
  out.dot_sigma = sigma_dot;

  // Back to raw units: W = W' F / r0, o = o0 + r0 o'.
  out.calibration.compensation_matrix = Matrix3(w) * field / r0;
  out.calibration.offset = o0 + r0 * o;
  out.calibration.field_norm = field;
  out.alignment = polar_rotation(out.calibration.compensation_matrix * calibration.compensation_matrix.inverse());
  out.roll_pitch_yaw_deg = roll_pitch_yaw_deg(out.alignment);
  out.inclination_deg = rad_to_deg(dip);

  // Uncertainty from the covariance of the last pass (residuals at unit variance by their weights): the
  // rotation vector phi of W_b -> exp([phi]x) W_b is vee(skew(dW W^-1)) (docs/alignment.md section 5).
  if (problem) {
    ceres::Covariance::Options covariance_options;
    covariance_options.algorithm_type = ceres::DENSE_SVD;
    covariance_options.null_space_rank = -1;
    covariance_options.min_reciprocal_condition_number = 1e-14;
    ceres::Covariance covariance(covariance_options);
    const std::vector<std::pair<const double*, const double*>> blocks = {{w.data(), w.data()}, {&dip, &dip}};
    if (!covariance.Compute(blocks, &*problem)) {
      out.degenerate = true;
      out.message =
          "the attitudes do not determine the rotation (singular covariance): tilt the sensor as well as turning it";
      return out;
    }
    Eigen::Matrix<double, 9, 9, Eigen::RowMajor> cov_w;
    covariance.GetCovarianceBlock(w.data(), w.data(), cov_w.data());
    double var_dip = 0.0;
    covariance.GetCovarianceBlock(&dip, &dip, &var_dip);
    const Matrix3 w_inverse = Matrix3(w).inverse();
    Eigen::Matrix<double, 3, 9> to_phi;
    for (int e = 0; e < 9; ++e) {
      Matrix3 dw = Matrix3::Zero();
      dw(e / 3, e % 3) = 1.0;  // row-major parameter order
      const Matrix3 x = dw * w_inverse;
      to_phi.col(e) = 0.5 * Vector3(x(2, 1) - x(1, 2), x(0, 2) - x(2, 0), x(1, 0) - x(0, 1));
    }
    const Matrix3 cov_phi = to_phi * cov_w * to_phi.transpose();
    // Roll, pitch, yaw of exp([phi]x) R, by central differences.
    Matrix3 to_angles;
    constexpr double kStep = 1e-6;
    for (int j = 0; j < 3; ++j) {
      const Matrix3 plus = Eigen::AngleAxisd(kStep, Vector3::Unit(j)).toRotationMatrix() * out.alignment;
      const Matrix3 minus = Eigen::AngleAxisd(-kStep, Vector3::Unit(j)).toRotationMatrix() * out.alignment;
      to_angles.col(j) = (roll_pitch_yaw_deg(plus) - roll_pitch_yaw_deg(minus)) / (2.0 * kStep);
    }
    out.rotation_sigma_deg = cov_phi.diagonal().cwiseSqrt() * rad_to_deg(1.0);
    out.sigma_deg = (to_angles * cov_phi * to_angles.transpose()).diagonal().cwiseSqrt();
    out.inclination_sigma_deg = rad_to_deg(std::sqrt(var_dip));
  }
  out.dip_spread_deg = standard_deviation(gravity_field_angles_deg(out.calibration, y_all, up));
  out.ok = true;
  return out;
}

}  // namespace magbench
