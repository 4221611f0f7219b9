#include "magbench/solvers/twostep.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "magbench/solvers/algebraic.hpp"

namespace magbench {
namespace {

// Unit "direction" E_jl of the symmetric parameter w_jl (e_j e_l^T + e_l e_j^T, or e_j e_j^T).
template <int Dim>
Matrix<Dim> symmetric_unit(int j, int l) {
  Matrix<Dim> e = Matrix<Dim>::Zero();
  e(j, l) = 1.0;
  e(l, j) = 1.0;
  return e;
}

template <int Dim>
SolverSummary<Dim> fit_twostep(const Moments<Dim>& moments, const TwoStepOptions& options) {
  constexpr int n = kQuadricSize<Dim>;
  constexpr int params = Dim * (Dim + 1) / 2 + Dim;
  // Gauss-Newton is equivariant in the field (rho scales as its square): it runs with a field of 1 and
  // Solver::run scales W to the reference, since J^T J holds the fourth power of W (overflow at 1e100).
  const double field = 1.0;
  const double variance = std::pow(options.sigma, 2);
  const int max_iterations = options.max_iterations;

  const QuadricMatrix<Dim> scatter = quadric_scatter<Dim>(moments);
  // The start: the trace-normalised fit, on the same moments.
  SolverSummary<Dim> summary = trace_normalised_fit<Dim>(moments, scatter, FitKind::kFull);
  if (!summary.converged()) return summary;
  Matrix<Dim> w = field * compensation_from_metric<Dim>(summary.calibration.metric(), CanonicalForm::kSymmetric);
  Vector<Dim> b = summary.calibration.offset;
  summary.status = SolverStatus::kNoConvergence;
  summary.iterations = 0;

  for (int k = 0; k < max_iterations; ++k) {
    // x = W (y - b) = (scale W) u + W (centre - b), u the normalised samples.
    const QuadricMatrix<Dim> map = affine_quadric_map<Dim>(moments.scale * w, w * (moments.centre - b));
    const Eigen::PartialPivLU<Matrix<Dim>> lu(w);
    const Matrix<Dim> g = lu.solve(Matrix<Dim>::Identity());  // d = G x
    // Residual and Jacobian rows as phi(x) coefficients: rho = |x|^2 - r^2 - sigma^2 tr(W^T W).
    const QuadricVector<Dim> rho =
        join_quadric<Dim>(Matrix<Dim>::Identity(), Vector<Dim>::Zero(), -(field * field + variance * w.squaredNorm()));
    Eigen::Matrix<double, params, n> jac = Eigen::Matrix<double, params, n>::Zero();
    int row = 0;
    for (int j = 0; j < Dim; ++j) {
      for (int l = j; l < Dim; ++l) {
        const Matrix<Dim> e = symmetric_unit<Dim>(j, l);
        // d|W d|^2 / dw = x^T (E G + G E) x
        jac.row(row) = join_quadric<Dim>(e * g + g * e, Vector<Dim>::Zero(), 0.0).transpose();
        jac(row, n - 1) = -variance * 2.0 * (w.transpose() * e).trace();
        ++row;
      }
    }
    for (int m = 0; m < Dim; ++m) jac.row(row++).template segment<Dim>(n - 1 - Dim) = -2.0 * w.col(m).transpose();
    // The scatter of the corrected samples is T S T^T (T = map), so J^T J = (J T) S (J T)^T and
    // J^T r = (J T) S (T^T rho): products of 9 x 10 matrices (3-D) instead of forming T S T^T. Coefficient
    // by coefficient (lazyProduct): Eigen's general product packs and blocks them as for large matrices,
    // which at this size costs more than the arithmetic.
    const Eigen::Matrix<double, params, n> jac_map = jac.lazyProduct(map);
    const Eigen::Matrix<double, params, n> jac_map_s = jac_map.lazyProduct(scatter);
    const Eigen::Matrix<double, params, params> jtj = jac_map_s.lazyProduct(jac_map.transpose());
    const Eigen::Matrix<double, params, 1> jtr =
        jac_map_s.lazyProduct(QuadricVector<Dim>(map.transpose().lazyProduct(rho)));
    const Eigen::LDLT<Eigen::Matrix<double, params, params>> ldlt(jtj);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) {
      summary.status = SolverStatus::kNumericalFailure;
      summary.message = "the Gauss-Newton normal equations are singular";
      return summary;
    }
    const Eigen::Matrix<double, params, 1> step = -ldlt.solve(jtr);
    row = 0;
    for (int j = 0; j < Dim; ++j) {
      for (int l = j; l < Dim; ++l) {
        w(j, l) += step(row);
        w(l, j) = w(j, l);
        ++row;
      }
    }
    b += step.template tail<Dim>();
    // Size of the step in residual units: sqrt(step^T J^T J step / N) against r^2.
    const double change = std::sqrt(std::max(0.0, step.dot(jtj.lazyProduct(step))) / moments.count) / (field * field);
    summary.history.push_back({change, step.template tail<Dim>().norm() / field});
    summary.iterations = k + 1;
    if (!w.allFinite() || !b.allFinite()) break;
    if (change < options.step_tolerance) {
      summary.status = SolverStatus::kConverged;
      break;
    }
  }
  if (summary.status != SolverStatus::kConverged) {
    summary.message = fmt::format("Gauss-Newton did not converge to {:.3g} in {} iterations", options.step_tolerance,
                                  summary.iterations);
  }
  summary.calibration.compensation_matrix = w;
  summary.calibration.offset = b;
  summary.calibration.field_norm = field;
  return summary;
}

}  // namespace

OptionTable<TwoStepOptions> TwoStepOptions::table() {
  using O = TwoStepOptions;
  OptionTable<O> table;
  table.real("sigma", &O::sigma, 0, 1e300, "noise sigma per axis (raw units) for the bias term mu")
      .common_stopping_test(&O::step_tolerance, "step_tolerance", &O::max_iterations, "max_iterations");
  return table;
}

SolverSummary<3> TwoStepSolver::solve_spatial(const SolverInput<3>& input) const {
  return fit_twostep<3>(input.moments,
                        typed_options(constant_option_table<TwoStepOptions>(), input.values, input.options));
}

SolverSummary<2> TwoStepSolver::solve_planar(const SolverInput<2>& input) const {
  return fit_twostep<2>(input.moments,
                        typed_options(constant_option_table<TwoStepOptions>(), input.values, input.options));
}

}  // namespace magbench
