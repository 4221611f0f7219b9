#include "magbench/solvers/merayo.hpp"

#include "magbench/solvers/algebraic.hpp"

namespace magbench {
namespace {

template <int Dim>
SolverSummary<Dim> fit_merayo(const Moments<Dim>& moments, FitKind kind) {
  const SmallMatrix basis = fit_basis<Dim>(kind);
  const SmallMatrix scatter = reduced_scatter(basis, quadric_scatter<Dim>(moments));
  // The first coefficient of every basis is A11: fix it to 1.
  SmallVector beta;
  if (!constrained_minimum(scatter, SmallVector::Unit(basis.cols(), 0), beta)) {
    return SolverSummary<Dim>::Failure(
        SolverStatus::kNumericalFailure,
        "the least-squares problem with A11 = 1 is singular: the data do not determine the quadric");
  }
  return summary_from_quadric<Dim>(in_basis(basis, beta), moments);
}

}  // namespace

SolverSummary<3> MerayoSolver::solve_spatial(const SolverInput<3>& input) const {
  return fit_merayo<3>(input.moments, input.kind);
}

SolverSummary<2> MerayoSolver::solve_planar(const SolverInput<2>& input) const {
  return fit_merayo<2>(input.moments, input.kind);
}

}  // namespace magbench
