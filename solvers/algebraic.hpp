// Building blocks of the algebraic fits: the coefficient subspace of a fit kind and the constrained
// minimisations of theta^T S theta that the methods differ by (docs/algorithms.md (A.15), (A.23)-(A.25)).
#pragma once

#include <Eigen/Core>

#include "magbench/solvers/quadric.hpp"
#include "magbench/solvers/solver.hpp"

namespace magbench {

// Columns span the quadric coefficients a fit kind allows: full (all), diag (no cross terms), eye (one
// common quadratic coefficient). theta = basis * beta.
template <int Dim>
SmallMatrix fit_basis(FitKind kind);

// basis^T S basis, the scatter of a fit kind's coefficients, and basis beta, their quadric: without the
// products (100 multiplications per entry's row and column) for the full fit, whose basis is the identity and
// leaves the numbers as they are. A basis of fit_basis (or a corner of one, as iterative's) is square only
// for the full fit, where it is the identity: a square basis is taken for the identity without comparing
// its 100 entries.
template <class Scatter>
SmallMatrix reduced_scatter(const SmallMatrix& basis, const Scatter& s) {
  if (basis.rows() == basis.cols()) return s;
  return basis.transpose() * s * basis;
}
template <class Coefficients>
SmallVector in_basis(const SmallMatrix& basis, const Coefficients& beta) {
  if (basis.rows() == basis.cols()) return beta;
  return basis * beta;
}

// argmin beta^T S beta subject to c^T beta = 1, through the null space of c^T (S may be singular, as on
// noise-free data), spanned by a Householder reflection of c. Returns false when c is zero or the reduced
// problem is not positive definite.
bool constrained_minimum(const SmallMatrix& s, const SmallVector& c, SmallVector& beta);

// Unit eigenvector of the smallest eigenvalue of a symmetric S.
SmallVector smallest_eigenvector(const SmallMatrix& s);

// Pylvanainen's fit: min theta^T S theta over the fit kind's subspace with trace(A) fixed.
template <int Dim>
SolverSummary<Dim> trace_normalised_fit(const Moments<Dim>& moments, const QuadricMatrix<Dim>& scatter, FitKind kind);

// Turns quadric coefficients (normalised coordinates) into a summary: converged with the ellipsoid's
// calibration, or a numerical failure saying why.
template <int Dim>
SolverSummary<Dim> summary_from_quadric(const QuadricVector<Dim>& theta, const Moments<Dim>& moments);

}  // namespace magbench
