#include "magbench/solvers/ml.hpp"

#include <ceres/ceres.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <deque>
#include <type_traits>

#include "magbench/solvers/closest_point.hpp"
#include "magbench/solvers/normal_equations.hpp"
#include "magbench/solvers/registry.hpp"  // the typed struct's default choices for init: the registry's solvers

namespace magbench {
namespace {

// C and its Jacobian, computed once per evaluation for all N residual blocks.
template <int Dim>
class SharedInstrument final : public ceres::EvaluationCallback {
 public:
  explicit SharedInstrument(const double* theta) : theta_(theta), block_(theta) {}
  // Always recomputed: Ceres' covariance evaluates at the final point after the solver's last trial step.
  void PrepareForEvaluation(bool, bool) override { block_ = InstrumentBlock<Dim>(theta_); }
  const InstrumentBlock<Dim>& block() const { return block_; }

 private:
  const double* theta_;
  InstrumentBlock<Dim> block_;
};

// e = kappa (y' - o' - C' u): the sample's offset from its point on the ellipsoid, in units of the field
// (the frame's, where the field is 1; kappa, the start's mean gain, is a constant).
template <int Dim>
class OrthogonalDistance final : public ceres::SizedCostFunction<Dim, kInstrumentParameters<Dim>, Dim> {
 public:
  static constexpr int P = kInstrumentParameters<Dim>;
  OrthogonalDistance(const Vector<Dim>& sample, double kappa, const SharedInstrument<Dim>& shared)
      : sample_(sample), kappa_(kappa), shared_(shared) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const InstrumentBlock<Dim>& block = shared_.block();
    const Eigen::Map<const Vector<Dim>> offset(parameters[0] + kShapeParameters<Dim>);
    const Eigen::Map<const Vector<Dim>> u(parameters[1]);
    Eigen::Map<Vector<Dim>> e(residuals);
    e = kappa_ * (sample_ - offset - block.distortion * u);
    if (jacobians == nullptr) return true;
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, Dim, P, Eigen::RowMajor>> j(jacobians[0]);
      j.setZero();
      // de_a / dC_ab = -kappa u_b for the upper entries (a, b).
      for (int k = 0; k < kShapeParameters<Dim>; ++k) {
        const int a = upper_row<Dim>(k), b = upper_col<Dim>(k);
        j.row(a).template head<kShapeParameters<Dim>>() -= (kappa_ * u(b)) * block.jacobian.row(k);
      }
      j.template rightCols<Dim>() = -kappa_ * Matrix<Dim>::Identity();
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, Dim, Dim, Eigen::RowMajor>> de_du(jacobians[1]);
      de_du = -kappa_ * block.distortion;
    }
    return true;
  }

 private:
  Vector<Dim> sample_;
  double kappa_;
  const SharedInstrument<Dim>& shared_;
};

// Variable projection: each direction at its optimum given theta, i.e. the sample's closest point on the
// ellipsoid o + A S^{Dim-1}, A = C (the field is 1 in the frame). With A = U diag(sigma) V^T and
// d' = U^T (y - o), that point is A u, u' = V^T u, u'_k = sigma_k d'_k / (sigma_k^2 - mu), where
// mu < sigma_min^2 solves
//   f(mu) = sum_k (sigma_k d'_k / (sigma_k^2 - mu))^2 - 1 = 0                                   (A.41)
// (solvers/closest_point.hpp: 64 samples side by side, Newton from mu = 0, where f(0) = |W'(y' - o')|^2 - 1
// is small for a sample near the ellipsoid; the bracketed one-sample Newton as the fallback).
// The residual is the signed distance r = n^T e (e = y - o - A u, n the outward normal); by the envelope
// theorem its gradient is n^T de/dtheta at fixed u, and n^T is exactly the projection that eliminates
// the direction's tangent update from the Gauss-Newton system (the Schur complement of its 2 x 2 block).
static_assert(kClosestPointBatch == kNormalBatch);

template <int Dim>
struct DistanceModel {
  static constexpr int P = kInstrumentParameters<Dim>;
  using Gradient = Eigen::Matrix<double, P, 1>;
  struct Prepared {
    InstrumentBlock<Dim> block;
    Vector<Dim> offset;
    Matrix<Dim> u, v;
    Vector<Dim> sigma;
  };

  double kappa = 1.0;

  Prepared prepare(const double* theta) const {
    Prepared p{InstrumentBlock<Dim>(theta), Eigen::Map<const Vector<Dim>>(theta + kShapeParameters<Dim>), {}, {}, {}};
    const Eigen::JacobiSVD<Matrix<Dim>> svd(p.block.distortion, Eigen::ComputeFullU | Eigen::ComputeFullV);
    p.u = svd.matrixU();
    p.v = svd.matrixV();
    p.sigma = svd.singularValues();
    return p;
  }

  bool residuals(const Prepared& p, const SampleBatch<Dim>& y, ResidualBatch& r, GradientBatch<Dim>* gradients) const {
    using Row = Eigen::Array<double, 1, kNormalBatch>;
    using RowMap = Eigen::Map<Row, Eigen::Aligned64>;
    ClosestPointBatch<Dim> batch;
    // d = U^T (y - o), row by row across the samples.
    Row centred[Dim];
    for (int j = 0; j < Dim; ++j) centred[j] = y.row(j).array() - p.offset(j);
    for (int k = 0; k < Dim; ++k) {
      RowMap d(batch.d[k]);
      d = p.u(0, k) * centred[0];
      for (int j = 1; j < Dim; ++j) d += p.u(j, k) * centred[j];
    }
    RowMap(batch.mu).setZero();  // f(0) = |W'(y' - o')|^2 - 1: small for a sample near the ellipsoid
    if (!closest_points<Dim>(p.sigma, batch)) return false;
    r = kappa * RowMap(batch.distance);
    if (gradients == nullptr) return true;
    // n = U m / |m| and u = V diag(1 / sigma) (d - e), then (A.42) row by row.
    Row length = RowMap(batch.normal[0]).square();
    for (int k = 1; k < Dim; ++k) length += RowMap(batch.normal[k]).square();
    const Row scale = -kappa / length.sqrt();  // -kappa / |m|
    Row normal[Dim], direction[Dim], w[Dim];
    for (int k = 0; k < Dim; ++k) w[k] = (RowMap(batch.d[k]) - RowMap(batch.offset[k])) / p.sigma(k);
    for (int a = 0; a < Dim; ++a) {
      normal[a] = p.u(a, 0) * RowMap(batch.normal[0]);
      direction[a] = p.v(a, 0) * w[0];
      for (int k = 1; k < Dim; ++k) {
        normal[a] += p.u(a, k) * RowMap(batch.normal[k]);
        direction[a] += p.v(a, k) * w[k];
      }
      normal[a] *= scale;  // -kappa n
    }
    for (int k = 0; k < kShapeParameters<Dim>; ++k) {
      gradients->row(k).array() = normal[upper_row<Dim>(k)] * direction[upper_col<Dim>(k)];
    }
    for (int a = 0; a < Dim; ++a) gradients->row(kShapeParameters<Dim> + a).array() = normal[a];
    return true;
  }
};

template <int Dim>
SolverSummary<Dim> fit_projection(const SolverInput<Dim>& input, const Solver* start_solver) {
  return refine_samples<Dim>(input, start_solver, DistanceModel<Dim>{});
}

// The literal formulation: 2N + 9 unknowns, directions on Ceres' SphereManifold, DENSE_SCHUR.
template <int Dim>
SolverSummary<Dim> fit_schur(const SolverInput<Dim>& input, const Solver* start_solver) {
  RefinementFrame<Dim> frame;
  SolverSummary<Dim> start = initial_calibration<Dim>(input, start_solver, frame);
  if (!start.converged()) return start;
  ParameterVector<Dim> theta = initial_parameters<Dim>(start.calibration, input.kind);
  const InstrumentBlock<Dim> initial(theta.data());
  const double kappa = start_gain<Dim>(start.calibration);
  const Vector<Dim> offset = theta.template tail<Dim>();
  const Eigen::Index n = input.samples.cols();

  // Each direction starts as the sample's central projection onto the start's ellipsoid.
  std::vector<double> directions(static_cast<std::size_t>(Dim * n));
  std::vector<double> start_distances(static_cast<std::size_t>(n));
  Samples<Dim> normalised = (input.samples.colwise() - frame.centre) / frame.scale;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Vector<Dim> x = initial.compensation * (Vector<Dim>(normalised.col(i)) - offset);
    const double radius = x.norm();
    if (!(radius > 0.0)) {
      start.status = SolverStatus::kNumericalFailure;
      start.message = "the start puts a sample at the ellipsoid's centre";
      return start;
    }
    Eigen::Map<Vector<Dim>>(directions.data() + Dim * i) = x / radius;
    start_distances[static_cast<std::size_t>(i)] =
        kappa * std::abs(radius - 1.0) / radius * (initial.distortion * x).norm();
  }

  CeresRun run = describe_run<Dim>(input, theta.data());
  const std::unique_ptr<ceres::LossFunction> loss =
      make_loss(input.values, start_distances, frame.field_norm, run.loss_scale);
  SharedInstrument<Dim> shared(theta.data());
  // Ceres 2.1's fixed-size SphereManifold<2> does not compile (a 2 x 1 row-major Jacobian): the circle is dynamic.
  std::conditional_t<Dim == 3, ceres::SphereManifold<3>, ceres::SphereManifold<ceres::DYNAMIC>> sphere(Dim);
  std::deque<OrthogonalDistance<Dim>> costs;
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.evaluation_callback = &shared;
  problem_options.disable_all_safety_checks = true;
  ceres::Problem problem(problem_options);
  for (Eigen::Index i = 0; i < n; ++i) {
    costs.emplace_back(Vector<Dim>(normalised.col(i)), kappa, shared);
    double* u = directions.data() + Dim * i;
    problem.AddResidualBlock(&costs.back(), loss.get(), theta.data(), u);
    problem.SetManifold(u, &sphere);
  }

  run.problem = &problem;
  run.schur = true;
  return run_ceres<Dim>(run, input, frame);
}

}  // namespace

OptionTable<MlOptions> MlOptions::table() { return table(refinement_starts(registered_solvers(), "ml")); }

OptionTable<MlOptions> MlOptions::table(std::vector<std::string> starts) {
  OptionTable<MlOptions> table;
  add_refinement_options(table, std::move(starts))
      .choice("elimination", &MlOptions::elimination, {"projection", "schur"},
              "how the directions go: projection (each at its closest point, Schur-projected normal equations in "
              "one pass) or schur (2N + 9 unknowns on SphereManifold, Ceres' DENSE_SCHUR); the same optimum");
  return table;
}

SolverSummary<3> MaximumLikelihoodSolver::solve_spatial(const SolverInput<3>& input) const {
  const Solver* start = start_solver(input.values);
  return typed_options<MlOptions>(input.values, input.options).elimination == MlOptions::Elimination::kSchur
             ? fit_schur<3>(input, start)
             : fit_projection<3>(input, start);
}

SolverSummary<2> MaximumLikelihoodSolver::solve_planar(const SolverInput<2>& input) const {
  const Solver* start = start_solver(input.values);
  return typed_options<MlOptions>(input.values, input.options).elimination == MlOptions::Elimination::kSchur
             ? fit_schur<2>(input, start)
             : fit_projection<2>(input, start);
}

}  // namespace magbench
