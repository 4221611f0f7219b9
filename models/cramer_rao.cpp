#include "magbench/models/cramer_rao.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>

#include "magbench/models/metrics.hpp"

namespace magbench {
namespace {

using Vector9 = Eigen::Matrix<double, 9, 1>;
constexpr int kRow[6] = {0, 0, 0, 1, 1, 2};
constexpr int kCol[6] = {0, 1, 2, 1, 2, 2};

// Gradient of rho = |W (y - o)| - r over (W upper, o), at the truth.
Vector9 residual_gradient(const Matrix3& w, const Vector3& centred) {
  const Vector3 x = w * centred;
  const Vector3 u = x / x.norm();
  Vector9 g;
  for (int k = 0; k < 6; ++k) g(k) = u(kRow[k]) * centred(kCol[k]);
  g.tail<3>() = -w.transpose() * u;
  return g;
}

}  // namespace

Eigen::Matrix<double, 9, 9> fisher_information(const Calibration<3>& truth, const Samples<3>& noise_free,
                                               double sigma) {
  const Matrix3 w = compensation_from_metric<3>(truth.metric(), CanonicalForm::kUpperTriangular);
  Eigen::Matrix<double, 9, 9> fisher = Eigen::Matrix<double, 9, 9>::Zero();
  for (Eigen::Index i = 0; i < noise_free.cols(); ++i) {
    const Vector3 centred = noise_free.col(i) - truth.offset;
    const Vector3 u = (w * centred).normalized();
    // Projection onto the ellipsoid normal: the residual's noise has variance sigma^2 |W^T u|^2.
    const Vector9 g = residual_gradient(w, centred) / (w.transpose() * u).norm();
    fisher.noalias() += g * g.transpose();
  }
  return fisher / (sigma * sigma);
}

CramerRaoBound cramer_rao_bound(const Calibration<3>& truth, const Samples<3>& noise_free, double sigma) {
  CramerRaoBound bound;
  const Matrix3 w = compensation_from_metric<3>(truth.metric(), CanonicalForm::kUpperTriangular);
  const Eigen::Matrix<double, 9, 9> fisher = fisher_information(truth, noise_free, sigma);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> eig(fisher);
  if (!(eig.eigenvalues()(0) > 1e-12 * eig.eigenvalues()(8))) return bound;
  bound.covariance =
      eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  bound.valid = true;
  bound.offset_rms = std::sqrt(bound.covariance.bottomRightCorner<3, 3>().trace());

  // Delta method for the unit-determinant metric: dM_n = det^{-1/3} (dM - M tr(M^{-1} dM) / 3).
  const Matrix3 m = w.transpose() * w;
  const double det = m.determinant();
  const Matrix3 m_unit = m / std::cbrt(det);
  const Eigen::LDLT<Matrix3> m_factor(m);
  Eigen::Matrix<double, 9, 9> jacobian = Eigen::Matrix<double, 9, 9>::Zero();  // vec(M_n) over the parameters
  for (int k = 0; k < 6; ++k) {
    Matrix3 dw = Matrix3::Zero();
    dw(kRow[k], kCol[k]) = 1.0;
    const Matrix3 dm = dw.transpose() * w + w.transpose() * dw;
    const Matrix3 dm_unit = (dm - m * m_factor.solve(dm).trace() / 3.0) / std::cbrt(det);
    jacobian.col(k) = Eigen::Map<const Vector9>(dm_unit.data());
  }
  bound.shape_rms = std::sqrt((jacobian * bound.covariance * jacobian.transpose()).trace()) / m_unit.norm();

  // Corrected-magnitude error on uniform test directions.
  const Samples<3> directions = fibonacci_sphere(kMetricTestDirections);
  const Eigen::PartialPivLU<Matrix3> lu(w);
  double sum = 0.0;
  for (Eigen::Index t = 0; t < directions.cols(); ++t) {
    const Vector3 centred = lu.solve(Vector3(truth.field_norm * directions.col(t)));
    const Vector9 g = residual_gradient(w, centred);
    sum += g.dot(bound.covariance * g);
  }
  bound.magnitude_rms = std::sqrt(sum / static_cast<double>(directions.cols()));
  return bound;
}

}  // namespace magbench

namespace magbench {

AlignmentBound alignment_cramer_rao_bound(const Calibration<3>& truth, const Samples<3>& body_field,
                                          const Samples<3>& up, double inclination_deg, double sigma_mag,
                                          double sigma_accel) {
  using Matrix13 = Eigen::Matrix<double, 13, 13>;
  AlignmentBound bound;
  const Matrix3 w = truth.compensation_matrix;
  const Matrix3 w_inverse = w.inverse();
  const double field = truth.field_norm;
  const double dip = deg_to_rad(inclination_deg);
  if (!(std::abs(std::cos(dip)) > 1e-6)) return bound;
  Matrix13 fisher = Matrix13::Zero();
  Eigen::Matrix<double, 6, 1> weight;
  weight << Vector3::Constant(1.0 / sigma_mag), Vector3::Constant(1.0 / sigma_accel);
  for (Eigen::Index k = 0; k < body_field.cols(); ++k) {
    const Vector3 b = body_field.col(k);
    const Vector3 u = up.col(k);
    const Vector3 centred = w_inverse * b;  // y - o
    // Rows: y (3), a / |a| (3). Columns: W_b row-major (9), o (3), dip (1) | attitude (3).
    Eigen::Matrix<double, 6, 13> g = Eigen::Matrix<double, 6, 13>::Zero();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) g.block<3, 1>(0, 3 * i + j) = -w_inverse.col(i) * centred(j);  // d(W^-1) b
    }
    g.block<3, 3>(0, 9) = Matrix3::Identity();
    // R^T e_down = -u and R^T e_north from b = F (cos(dip) R^T e_n + sin(dip) R^T e_d).
    const Vector3 north = (b / field + std::sin(dip) * u) / std::cos(dip);
    g.block<3, 1>(0, 12) = w_inverse * (field * (-std::sin(dip) * north - std::cos(dip) * u));
    Eigen::Matrix<double, 6, 3> h;
    const auto cross = [](const Vector3& v) {
      Matrix3 m;
      m << 0.0, -v(2), v(1), v(2), 0.0, -v(0), -v(1), v(0), 0.0;
      return m;
    };
    h.topRows<3>() = w_inverse * cross(b);  // b -> b + b x eps for R -> R exp([eps]x)
    h.bottomRows<3>() = cross(u);
    g = weight.asDiagonal() * g;
    h = weight.asDiagonal() * h;
    const Matrix3 hh = h.transpose() * h;
    const Eigen::Matrix<double, 3, 13> hg = h.transpose() * g;
    fisher.noalias() += g.transpose() * g - hg.transpose() * hh.ldlt().solve(hg);
  }
  const Eigen::SelfAdjointEigenSolver<Matrix13> eig(fisher);
  if (!(eig.eigenvalues()(0) > 1e-12 * eig.eigenvalues()(12))) return bound;
  bound.covariance =
      eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  Eigen::Matrix<double, 3, 9> to_phi;  // phi = vee(skew(dW W^-1)), first order in dW
  for (int e = 0; e < 9; ++e) {
    Matrix3 dw = Matrix3::Zero();
    dw(e / 3, e % 3) = 1.0;
    const Matrix3 x = dw * w_inverse;
    to_phi.col(e) = 0.5 * Vector3(x(2, 1) - x(1, 2), x(0, 2) - x(2, 0), x(1, 0) - x(0, 1));
  }
  bound.rotation_covariance = to_phi * bound.covariance.topLeftCorner<9, 9>() * to_phi.transpose();
  bound.rotation_rms_deg = rad_to_deg(std::sqrt(bound.rotation_covariance.trace()));
  bound.dip_sigma_deg = rad_to_deg(std::sqrt(bound.covariance(12, 12)));
  bound.valid = true;
  return bound;
}

}  // namespace magbench
