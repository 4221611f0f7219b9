#include "magbench/solvers/algebraic.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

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

bool constrained_minimum(const SmallMatrix& s, const SmallVector& c, SmallVector& beta) {
  // beta = c / |c|^2 + N gamma with N an orthonormal basis of the complement of c.
  const Eigen::Index m = c.size();
  const Eigen::HouseholderQR<SmallMatrix> qr(c);
  const SmallMatrix q = qr.householderQ() * SmallMatrix::Identity(m, m);
  const SmallMatrix null_space = q.rightCols(m - 1);
  const SmallVector particular = c / c.squaredNorm();
  const Eigen::LDLT<SmallMatrix> ldlt(null_space.transpose() * s * null_space);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive() || ldlt.vectorD().minCoeff() <= 0.0) return false;
  beta = particular - null_space * ldlt.solve(null_space.transpose() * (s * particular));
  return beta.allFinite();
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
