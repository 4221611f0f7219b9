#include "magbench/solvers/nonlinear.hpp"

#include <cmath>

#include "magbench/solvers/normal_equations.hpp"
#include "magbench/solvers/registry.hpp"  // the typed struct's default choices for init: the registry's solvers

namespace magbench {
namespace {

// Each sample's residual in units of the field (the frame's, refinement.hpp), and its gradient over (upper
// entries of C, offset), for a batch of samples at once: every quantity below is a row across the batch.
// With the Sampson weight, r = kappa rho / |v|, v = W^T d rho/dx, kappa = the start's mean gain (a constant,
// so r stays in units of the field). Its derivatives, with x = W (y - o), z = W v / |v| and t = W^T q
// (q = d|v|/dx pulled back):
//   dr/dC = p x^T + q z^T,  dr/do = p,  p = kappa (-v / |v| + rho t / |v|^2),  q = kappa rho v / |v|^2.
template <int Dim>
struct MagnitudeModel {
  struct Prepared {
    InstrumentBlock<Dim> block;
    Vector<Dim> offset;
  };
  using Rows = Eigen::Array<double, Dim, kNormalBatch, Eigen::RowMajor>;

  double kappa = 1.0;
  bool squared = false, weighted = true;

  Prepared prepare(const double* theta) const {
    return {InstrumentBlock<Dim>(theta), Eigen::Map<const Vector<Dim>>(theta + kShapeParameters<Dim>)};
  }

  // W y and W^T y for upper-triangular W, row by row across the batch.
  static Rows times(const Matrix<Dim>& w, const Rows& y) {
    Rows out = Rows::Zero();
    for (int a = 0; a < Dim; ++a) {
      for (int b = a; b < Dim; ++b) out.row(a) += w(a, b) * y.row(b);
    }
    return out;
  }
  static Rows times_transpose(const Matrix<Dim>& w, const Rows& y) {
    Rows out = Rows::Zero();
    for (int a = 0; a < Dim; ++a) {
      for (int b = 0; b <= a; ++b) out.row(a) += w(b, a) * y.row(b);
    }
    return out;
  }

  bool residuals(const Prepared& prepared, const SampleBatch<Dim>& y, ResidualBatch& r,
                 GradientBatch<Dim>* gradients) const {
    const Matrix<Dim>& w = prepared.block.compensation;
    const Rows x = times(w, (y.colwise() - prepared.offset).array());
    const ResidualBatch n = x.colwise().squaredNorm().sqrt();
    if (!(n > 0.0).all()) return false;  // a sample at the centre: the residual is not differentiable there
    const ResidualBatch inv_n = n.inverse();
    const ResidualBatch rho = squared ? ResidualBatch(n.square() - 1.0) : ResidualBatch(n - 1.0);
    const Rows g = squared ? Rows(2.0 * x) : Rows(x.rowwise() * inv_n);
    const Rows v = times_transpose(w, g);
    Rows p, q, z;
    if (weighted) {
      const ResidualBatch nv = v.colwise().squaredNorm().sqrt();
      if (!(nv > 0.0).all()) return false;
      const ResidualBatch inv_nv = nv.inverse();
      r = kappa * rho * inv_nv;
      if (gradients == nullptr) return true;
      z = times(w, v.rowwise() * inv_nv);
      const Rows dg = squared ? Rows(2.0 * z) : Rows((z - g.rowwise() * (g * z).colwise().sum()).rowwise() * inv_n);
      const Rows t = times_transpose(w, dg);
      const ResidualBatch k = r * inv_nv;  // kappa rho / |v|^2
      p = t.rowwise() * k - v.rowwise() * (kappa * inv_nv);
      q = v.rowwise() * k;
    } else {
      const double c = squared ? 0.5 : 1.0;  // |x|^2 - 1 ~ 2 (|x| - 1): the same units
      r = c * rho;
      if (gradients == nullptr) return true;
      p = -c * v;
    }
    for (int k = 0; k < kShapeParameters<Dim>; ++k) {
      const int a = upper_row<Dim>(k), b = upper_col<Dim>(k);
      gradients->row(k) = (p.row(a) * x.row(b)).matrix();
      if (weighted) gradients->row(k) += (q.row(a) * z.row(b)).matrix();
    }
    gradients->template bottomRows<Dim>() = p.matrix();
    return true;
  }
};

template <int Dim>
SolverSummary<Dim> refine(const SolverInput<Dim>& input, const Solver* start_solver) {
  MagnitudeModel<Dim> model;
  const CeresOptions typed = typed_options<CeresOptions>(input.values, input.options);
  model.squared = typed.residual == CeresOptions::Residual::kSquared;
  model.weighted = typed.weighting;
  return refine_samples<Dim>(input, start_solver, model);
}

}  // namespace

OptionTable<CeresOptions> CeresOptions::table() { return table(refinement_starts(registered_solvers(), "ceres")); }

OptionTable<CeresOptions> CeresOptions::table(std::vector<std::string> starts) {
  OptionTable<CeresOptions> table;
  add_refinement_options(table, std::move(starts))
      .choice("residual", &CeresOptions::residual, {"magnitude", "squared"},
              "|W (y - o)| - F, or squared: |W (y - o)|^2 - F^2")
      .choice("weighting", &CeresOptions::weighting, {"on", "off"},
              "divide each residual by its first-order standard deviation |W^T u| (sensor-frame noise)");
  return table;
}

SolverSummary<3> NonlinearLeastSquaresSolver::solve_spatial(const SolverInput<3>& input) const {
  return refine<3>(input, start_solver(input.values));
}

SolverSummary<2> NonlinearLeastSquaresSolver::solve_planar(const SolverInput<2>& input) const {
  return refine<2>(input, start_solver(input.values));
}

}  // namespace magbench
