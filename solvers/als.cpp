#include "magbench/solvers/als.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

#include "magbench/solvers/algebraic.hpp"

namespace magbench {
namespace {

// Psi(s) = P0 + s P1 + s^2 P2 exactly (s = sigma^2 in normalised units; every Hermite product of degree
// <= 4 is a polynomial of degree <= 2 in s), so three evaluations give the coefficients.
struct AdjustedScatter {
  SmallMatrix p0, p1, p2;
  SmallMatrix at(double s) const { return p0 + s * p1 + s * s * p2; }
};

template <int Dim>
AdjustedScatter adjusted_scatter(const Moments<Dim>& m, const SmallMatrix& basis) {
  const auto reduced = [&](double s) -> SmallMatrix { return reduced_scatter(basis, quadric_scatter<Dim>(m, s)); };
  const SmallMatrix f0 = reduced(0.0), f1 = reduced(1.0), f2 = reduced(2.0);
  AdjustedScatter a;
  a.p0 = f0;
  a.p2 = 0.5 * (f2 - 2.0 * f1 + f0);
  a.p1 = f1 - f0 - a.p2;
  return a;
}

// The smallest eigenvalue of a symmetric A with its unit eigenvector u, and the largest, without a full
// eigendecomposition where a few solves give them: inverse iteration on A's LDL^T factorisation from u (the
// previous evaluation's vector) and power iteration from `top` for the largest. Newton's steps below land
// where the smallest eigenvalue is far below the next (ever closer to the singular point), so that inverse
// iteration converges in a few solves. The factorisation's inertia (Sylvester's law: as many negative
// pivots as negative eigenvalues) confirms that the eigenvalue found is the smallest; otherwise, and without
// convergence, SelfAdjointEigenSolver decides. The same eigenpair to rounding.
double smallest_eigenpair(const SmallMatrix& a, SmallVector& u, SmallVector& top, double& largest, bool decompose) {
  const Eigen::Index n = a.rows();
  const auto decomposed = [&] {
    const Eigen::SelfAdjointEigenSolver<SmallMatrix> eig(a);
    u = eig.eigenvectors().col(0);
    largest = eig.eigenvalues().maxCoeff();
    return eig.eigenvalues()(0);
  };
  if (decompose) return decomposed();
  const Eigen::LDLT<SmallMatrix> ldlt(a);
  if (ldlt.info() != Eigen::Success) return decomposed();
  const Eigen::Index negative = (ldlt.vectorD().array() < 0.0).count();
  if (negative > 1) return decomposed();
  if (u.size() != n) u = SmallVector::Constant(n, 1.0 / std::sqrt(static_cast<double>(n)));
  // Each solve shrinks u's error by the ratio rho of the smallest eigenvalue to the next, so the error left
  // is the last change times rho / (1 - rho): converged when the change is below 1e-14 and at most half the
  // one before (rho <= 1/2, measured); a slow iteration (close eigenvalues) goes to the decomposition.
  bool converged = false;
  double last_change = 0.0;
  for (int step = 0; step < 60 && !converged; ++step) {
    SmallVector x = ldlt.solve(u);
    const double norm = x.norm();
    if (!(norm > 0.0) || !std::isfinite(norm)) return decomposed();
    x /= norm;
    if (x.dot(u) < 0.0) x = -x;
    const double change = (x - u).norm();
    converged = change == 0.0 || (step > 0 && change <= 1e-14 && change <= 0.5 * last_change);
    last_change = change;
    u = x;
  }
  if (!converged) return decomposed();
  const double lambda = u.dot(a * u);  // the Rayleigh quotient: its error is the square of u's
  if ((lambda < 0.0) != (negative == 1)) return decomposed();
  if (top.size() != n) top = SmallVector::Constant(n, 1.0 / std::sqrt(static_cast<double>(n)));
  double estimate = 0.0;
  for (int step = 0; step < 200; ++step) {
    SmallVector y = a * top;
    const double quotient = top.dot(y);
    top = y / y.norm();
    // The largest only scales the tolerances of estimate_variance: a millionth of it is plenty.
    if (std::abs(quotient - estimate) <= 1e-6 * std::abs(quotient)) {
      estimate = quotient;
      break;
    }
    estimate = quotient;
  }
  largest = estimate;
  return lambda;
}

// The smallest s >= 0 at which lambda_min(Psi(s)) = 0, by Newton steps (the derivative of the smallest
// eigenvalue is v^T Psi'(s) v) kept inside a bisection bracket. Returns a negative value on failure;
// v is the null vector of Psi at the returned s (the estimate itself).
// decompose: every evaluation by the full eigendecomposition, for precision=float, whose rounded moments put
// the root at float's rounding noise, where the path of Newton's steps (and the count of evaluations) follows
// the last bits of each eigenvalue: that path is kept as it was.
double estimate_variance(const AdjustedScatter& psi, int& evaluations, SmallVector& v, bool decompose) {
  double largest = 0.0;
  SmallVector top;
  const auto smallest = [&](double s, SmallVector& u) {
    ++evaluations;
    double largest_here = 0.0;
    const double lambda = smallest_eigenpair(psi.at(s), u, top, largest_here, decompose);
    largest = std::max(largest, largest_here);
    return lambda;
  };
  const double at_zero = smallest(0.0, v);
  if (at_zero <= 1e-13 * largest) return 0.0;  // the data fit a quadric exactly: no noise
  // lambda_min(s) is nearly concave and decreasing, so the tangent at 0 lands just past the root and
  // Newton's method closes in from there; a bracket keeps every step safe.
  const auto slope_at = [&](double s, const SmallVector& u) { return u.dot((psi.p1 + 2.0 * s * psi.p2) * u); };
  double lo = 0.0, hi = -1.0;  // bracket: lambda_min(lo) > 0 >= lambda_min(hi); hi < 0 while unknown
  double s = at_zero / std::max(-slope_at(0.0, v), 1e-300);
  for (int step = 0; step < 100; ++step) {
    if (hi < 0.0 && s > 4.0) return -1.0;  // noise as large as the data: nothing to estimate
    const double f = smallest(s, v);
    // Below the rounding noise of the eigenvalue itself, further steps only wander.
    if (std::abs(f) <= 64.0 * std::numeric_limits<double>::epsilon() * largest) break;
    (f > 0.0 ? lo : hi) = s;
    const double slope = slope_at(s, v);
    double next = slope < 0.0 ? s - f / slope : -1.0;
    if (!(next > lo && (hi < 0.0 || next < hi))) next = hi > 0.0 ? 0.5 * (lo + hi) : 2.0 * s;
    if (std::abs(next - s) <= 1e-12 * s) break;  // converged: keep the s that v belongs to
    s = next;
  }
  return s;
}

template <int Dim>
SolverSummary<Dim> fit_als(const Moments<Dim>& moments, const AlsOptions& options, FitKind kind, bool decompose) {
  const SmallMatrix basis = fit_basis<Dim>(kind);
  const AdjustedScatter psi = adjusted_scatter<Dim>(moments, basis);
  double variance = 0.0;
  int evaluations = 0;
  SmallVector beta;
  if (!options.sigma) {
    variance = estimate_variance(psi, evaluations, beta, decompose);
    if (variance < 0.0) {
      return SolverSummary<Dim>::Failure(
          SolverStatus::kNumericalFailure,
          "the noise variance cannot be estimated: the adjusted matrix stays positive definite");
    }
  } else {
    variance = std::pow(*options.sigma / moments.scale, 2);
    beta = smallest_eigenvector(psi.at(variance));
  }
  SolverSummary<Dim> summary = summary_from_quadric<Dim>(in_basis(basis, beta), moments);
  summary.diagnostics.emplace_back("noise_sigma", std::sqrt(variance) * moments.scale);
  if (evaluations > 0) summary.diagnostics.emplace_back("noise_estimate_evaluations", evaluations);
  return summary;
}

}  // namespace

OptionTable<AlsOptions> AlsOptions::table() {
  OptionTable<AlsOptions> table;
  table.real("sigma", &AlsOptions::sigma, 0, 1e300, "noise standard deviation per axis, raw units", "estimate");
  return table;
}

SolverSummary<3> AlsSolver::solve_spatial(const SolverInput<3>& input) const {
  return fit_als<3>(input.moments, typed_options(constant_option_table<AlsOptions>(), input.values, input.options),
                    input.kind, input.values.text("precision") == "float");
}

SolverSummary<2> AlsSolver::solve_planar(const SolverInput<2>& input) const {
  return fit_als<2>(input.moments, typed_options(constant_option_table<AlsOptions>(), input.values, input.options),
                    input.kind, input.values.text("precision") == "float");
}

}  // namespace magbench
