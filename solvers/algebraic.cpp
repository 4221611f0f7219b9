#include "magbench/solvers/algebraic.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <cmath>

namespace magbench {

template <int Dim>
SmallMatrix fit_basis(FitKind kind) {
  constexpr int n = kQuadricSize<Dim>;
  constexpr int cross = Dim * (Dim - 1) / 2;
  if (kind == FitKind::kFull) return SmallMatrix::Identity(n, n);
  const int quadratic = kind == FitKind::kDiagonal ? Dim : 1;
  SmallMatrix basis = SmallMatrix::Zero(n, quadratic + Dim + 1);
  for (int j = 0; j < Dim; ++j) basis(j, kind == FitKind::kDiagonal ? j : 0) = 1.0;
  for (int j = 0; j <= Dim; ++j) basis(Dim + cross + j, quadratic + j) = 1.0;  // linear terms and constant
  return basis;
}

namespace {

// constrained_minimum for coefficient vectors of size M (at compile time, so that the small algebra is
// unrolled: every fit kind's size is one of 2 .. 10).
// The null space of c^T is spanned by the last m - 1 columns of the Householder reflection H = I - tau v v^T
// that maps c onto the first axis (H c = alpha e_1; as HouseholderQR(c) computes it), so that the reduced
// matrix N^T S N is the trailing block of H S H = S - tau (v w^T + w v^T) + tau^2 (v^T w) v v^T with
// w = S v: O(m^2) operations on the reflector instead of forming Q and two matrix products.
template <int M>
bool constrained_minimum_sized(const SmallMatrix& s, const SmallVector& c, SmallVector& beta) {
  using Vec = Eigen::Matrix<double, M, 1>;
  using ReducedVec = Eigen::Matrix<double, M - 1, 1>;
  using ReducedMat = Eigen::Matrix<double, M - 1, M - 1>;
  constexpr Eigen::Index m = M;
  const double c_norm = c.norm();
  if (!(c_norm > 0.0) || !std::isfinite(c_norm)) return false;
  // The reflector, with v_1 = c_1 - alpha and alpha of the opposite sign to c_1 (no cancellation).
  Vec v = c;
  const double alpha = c(0) >= 0.0 ? -c_norm : c_norm;
  v(0) -= alpha;
  const double tau = 2.0 / v.squaredNorm();
  Vec w;
  for (Eigen::Index i = 0; i < m; ++i) w(i) = s.row(i).dot(v.transpose());
  const double curvature = tau * tau * v.dot(w);
  ReducedMat reduced;
  for (Eigen::Index j = 1; j < m; ++j) {
    for (Eigen::Index i = 1; i < m; ++i) {
      reduced(i - 1, j - 1) = s(i, j) - tau * (v(i) * w(j) + w(i) * v(j)) + curvature * (v(i) * v(j));
    }
  }
  const Eigen::LDLT<ReducedMat> ldlt(reduced);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive() || ldlt.vectorD().minCoeff() <= 0.0) return false;
  // beta = c / |c|^2 + N gamma, gamma = -(N^T S N)^{-1} N^T S (c / |c|^2).
  const Vec particular = c / (c_norm * c_norm);
  Vec sp;
  for (Eigen::Index i = 0; i < m; ++i) sp(i) = s.row(i).dot(particular.transpose());
  const double sp_along = tau * v.dot(sp);
  ReducedVec rhs;
  for (Eigen::Index i = 1; i < m; ++i) rhs(i - 1) = sp(i) - sp_along * v(i);
  const ReducedVec gamma = ldlt.solve(rhs);
  // N gamma = H [0; gamma].
  const double gamma_along = tau * v.template tail<M - 1>().dot(gamma);
  beta.resize(m);
  beta(0) = particular(0) + gamma_along * v(0);
  for (Eigen::Index i = 1; i < m; ++i) beta(i) = particular(i) - (gamma(i - 1) - gamma_along * v(i));
  return beta.allFinite();
}

}  // namespace

bool constrained_minimum(const SmallMatrix& s, const SmallVector& c, SmallVector& beta) {
  switch (c.size()) {
    case 2:
      return constrained_minimum_sized<2>(s, c, beta);
    case 3:
      return constrained_minimum_sized<3>(s, c, beta);
    case 4:
      return constrained_minimum_sized<4>(s, c, beta);
    case 5:
      return constrained_minimum_sized<5>(s, c, beta);
    case 6:
      return constrained_minimum_sized<6>(s, c, beta);
    case 7:
      return constrained_minimum_sized<7>(s, c, beta);
    case 8:
      return constrained_minimum_sized<8>(s, c, beta);
    case 9:
      return constrained_minimum_sized<9>(s, c, beta);
    case 10:
      return constrained_minimum_sized<10>(s, c, beta);
    default:
      return false;  // no fit has fewer than 2 coefficients; a SmallVector holds at most 10
  }
}

SmallVector smallest_eigenvector(const SmallMatrix& s) {
  const Eigen::SelfAdjointEigenSolver<SmallMatrix> eig(s);
  return eig.eigenvectors().col(0);
}

template <int Dim>
SolverSummary<Dim> summary_from_quadric(const QuadricVector<Dim>& theta, const Moments<Dim>& moments) {
  SolverSummary<Dim> summary;
  summary.message = ellipsoid_from_quadric<Dim>(theta, moments, summary.calibration);
  summary.status = summary.message.empty() ? SolverStatus::kConverged : SolverStatus::kNumericalFailure;
  summary.iterations = 1;
  return summary;
}

template <int Dim>
SolverSummary<Dim> trace_normalised_fit(const Moments<Dim>& moments, const QuadricMatrix<Dim>& scatter, FitKind kind) {
  const SmallMatrix basis = fit_basis<Dim>(kind);
  const QuadricVector<Dim> trace = join_quadric<Dim>(Matrix<Dim>::Identity(), Vector<Dim>::Zero(), 0.0);
  SmallVector beta;
  if (!constrained_minimum(reduced_scatter(basis, scatter), in_basis(basis.transpose(), trace), beta)) {
    return SolverSummary<Dim>::Failure(
        SolverStatus::kNumericalFailure,
        "the trace-normalised least-squares problem is singular: the data do not determine the quadric");
  }
  return summary_from_quadric<Dim>(in_basis(basis, beta), moments);
}

template SolverSummary<2> trace_normalised_fit<2>(const Moments<2>&, const QuadricMatrix<2>&, FitKind);
template SolverSummary<3> trace_normalised_fit<3>(const Moments<3>&, const QuadricMatrix<3>&, FitKind);
template SmallMatrix fit_basis<2>(FitKind);
template SmallMatrix fit_basis<3>(FitKind);
template SolverSummary<2> summary_from_quadric<2>(const QuadricVector<2>&, const Moments<2>&);
template SolverSummary<3> summary_from_quadric<3>(const QuadricVector<3>&, const Moments<3>&);

}  // namespace magbench
