#include "magbench/solvers/refinement.hpp"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "magbench/models/error_model.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/solvers/buffer.hpp"

namespace magbench {

template <int Dim>
InstrumentBlock<Dim>::InstrumentBlock(const double* theta) {
  distortion.setZero();
  jacobian.setZero();
  if constexpr (Dim == 3) {
    // Eq. (2) of the paper, rows scaled by s_i; the Jacobian's rows follow the upper entries C11 C12 C13 C22 C23 C33
    // and its columns s1 s2 s3 alpha beta gamma.
    const double s1 = theta[0], s2 = theta[1], s3 = theta[2];
    const double ca = std::cos(theta[3]), sa = std::sin(theta[3]);
    const double cb = std::cos(theta[4]), sb = std::sin(theta[4]);
    const double cg = std::cos(theta[5]), sg = std::sin(theta[5]);
    distortion = InstrumentParameters{Vector3(s1, s2, s3), theta[3], theta[4], theta[5]}.matrix();  // models/: eq. (2)
    jacobian.row(0) << ca * cg, 0, 0, -s1 * sa * cg, 0, -s1 * ca * sg;
    jacobian.row(1) << sa * cg, 0, 0, s1 * ca * cg, 0, -s1 * sa * sg;
    jacobian.row(2) << sg, 0, 0, 0, 0, s1 * cg;
    jacobian.row(3) << 0, cb, 0, 0, -s2 * sb, 0;
    jacobian.row(4) << 0, sb, 0, 0, s2 * cb, 0;
    jacobian.row(5) << 0, 0, 1, 0, 0, 0;
  } else {
    const double s1 = theta[0], s2 = theta[1];
    const double ca = std::cos(theta[2]), sa = std::sin(theta[2]);
    distortion << s1 * ca, s1 * sa, 0.0, s2;
    jacobian.row(0) << ca, 0, -s1 * sa;
    jacobian.row(1) << sa, 0, s1 * ca;
    jacobian.row(2) << 0, 1, 0;
  }
  compensation = distortion.template triangularView<Eigen::Upper>().solve(Matrix<Dim>::Identity());
}

template <int Dim>
Calibration<Dim> RefinementFrame<Dim>::to_normalised(const Calibration<Dim>& raw) const {
  Calibration<Dim> n = raw;
  n.compensation_matrix = raw.compensation_matrix * (scale / raw.field_norm);
  n.offset = (raw.offset - centre) / scale;
  n.field_norm = 1.0;
  return n;
}

template <int Dim>
Calibration<Dim> RefinementFrame<Dim>::to_raw(const Calibration<Dim>& normalised) const {
  Calibration<Dim> r = normalised;
  r.compensation_matrix = normalised.compensation_matrix * (field_norm / scale);
  r.offset = centre + scale * normalised.offset;
  r.field_norm = field_norm;
  return r;
}

std::vector<std::string> refinement_starts(const std::vector<std::unique_ptr<const Solver>>& solvers,
                                           const std::string& solver_name) {
  std::vector<std::string> starts;
  for (const auto& solver : solvers) {
    if (solver->name() != solver_name && solver->working_units() == nullptr) starts.push_back(solver->name());
  }
  starts.emplace_back("identity");
  return starts;
}

RefinementOptions refinement_options(const OptionValues& values, const SolverOptions& options) {
  OptionTable<RefinementOptions> table;
  add_refinement_options(table, {});  // reading needs no choices
  RefinementOptions typed = table.read(values);
  table.read_common(options, typed);
  return typed;
}

const Solver* RefinementSolver::start_solver(const OptionValues& values) const {
  const std::string& init = values.text("init");
  if (init == "identity") return nullptr;
  for (const auto& solver : starts_()) {
    if (solver->name() == init) return solver.get();
  }
  throw InputError(fmt::format("--opt init={}: no such solver to start from", init));
}

template <int Dim>
SolverSummary<Dim> initial_calibration(const SolverInput<Dim>& input, const Solver* start_solver,
                                       RefinementFrame<Dim>& frame) {
  frame.centre = input.moments.centre;
  frame.scale = input.moments.scale;
  SolverSummary<Dim> start;
  if (start_solver == nullptr) {
    // W = g I and o = 0, the gain g putting the samples' RMS magnitude at the field.
    const double rms = std::sqrt(input.samples.colwise().squaredNorm().mean());
    start.calibration.field_norm = input.options.field_norm.value_or(rms);
    start.calibration.compensation_matrix = Matrix<Dim>::Identity() * (start.calibration.field_norm / rms);
    start.status = SolverStatus::kConverged;
  } else {
    const Solver& solver = *start_solver;
    SolverOptions options = input.options;
    options.method_options.clear();
    options.canonical_form.reset();  // the start as its solver computed it: no decomposition in between
    const std::vector<FitKind> kinds = solver.fit_kinds();
    if (std::find(kinds.begin(), kinds.end(), input.kind) == kinds.end()) options.fit_kind.reset();
    // A start that is a function of the moments alone (als, ellipsoid, ...) is solved from the moments the input
    // check has already summed: bit for bit its batch answer on these samples (Solver::solve_moments), without
    // a second pass. Float moments (precision=float) are not the start's own double ones: it reads the samples.
    const OptionValues start_values = OptionValues::parse(solver.accepted_option_specs(), {}, solver.name());
    const bool double_moments =
        embedded_settings(input.values, input.options.method_options).precision == Precision::kDouble;
    start = double_moments && solver.streaming_refusal(start_values).empty()
                ? solver.solve_moments(input.moments, input.samples.cols(), options)
                : solver.solve(input.samples, options);
    if (!start.converged()) {
      start.status = SolverStatus::kNumericalFailure;
      start.message = fmt::format("the start from '{}' failed ({}); choose another with --opt init=...", solver.name(),
                                  start.message);
      return start;
    }
  }
  frame.field_norm = start.calibration.field_norm;
  start.calibration = frame.to_normalised(start.calibration);
  return start;
}

std::unique_ptr<ceres::LossFunction> make_loss(const OptionValues& values, const std::vector<double>& start_residuals,
                                               double field_norm, double& loss_scale) {
  using Loss = RefinementOptions::Loss;
  const RefinementOptions typed = refinement_options(values, SolverOptions{});
  loss_scale = 0.0;
  if (typed.loss == Loss::kNone) return nullptr;
  double scale = 0.0;  // in units of the field, as the residuals
  if (!typed.loss_scale) {
    const double spread = robust_sigma(start_residuals, 0.0);  // the standard deviation, for Gaussian residuals
    scale = (typed.loss == Loss::kCauchy ? 2.385 : 1.345) * spread;
    if (!(scale > 0.0)) scale = 1e-12;  // noise-free start: any outlier is infinitely far out
  } else {
    scale = *typed.loss_scale / field_norm;
  }
  loss_scale = scale * field_norm;
  if (typed.loss == Loss::kHuber) return std::make_unique<ceres::HuberLoss>(scale);
  if (typed.loss == Loss::kCauchy) return std::make_unique<ceres::CauchyLoss>(scale);
  return std::make_unique<ceres::SoftLOneLoss>(scale);
}

namespace {

// ceres::Covariance's DENSE_SVD with automatic truncation (null_space_rank = -1), done here on a Jacobian the
// solver already holds: J (over the free parameters) = U diag(sigma) V^T, covariance V diag(1 / sigma^2) V^T
// over the singular values with sigma / sigma_max >= sqrt(1e-14) (Ceres' default
// min_reciprocal_condition_number), zero elsewhere; fixed parameters (a diagonal fit's angles) get zero.
template <int P>
bool covariance_from_jacobian(const Eigen::MatrixXd& jacobian, const std::vector<int>& free_parameters,
                              Eigen::Matrix<double, P, P, Eigen::RowMajor>& covariance) {
  Eigen::MatrixXd tangent(jacobian.rows(), static_cast<Eigen::Index>(free_parameters.size()));
  for (std::size_t k = 0; k < free_parameters.size(); ++k)
    tangent.col(static_cast<Eigen::Index>(k)) = jacobian.col(free_parameters[k]);
  if (!tangent.allFinite()) return false;
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(tangent, Eigen::ComputeThinV);
  const Eigen::VectorXd& sigma = svd.singularValues();
  Eigen::VectorXd inverse_squared = Eigen::VectorXd::Zero(sigma.size());
  const double min_ratio = std::sqrt(1e-14);
  for (Eigen::Index i = 0; i < sigma.size() && sigma(i) / sigma(0) >= min_ratio; ++i)
    inverse_squared(i) = 1.0 / (sigma(i) * sigma(i));
  const Eigen::MatrixXd c = svd.matrixV() * inverse_squared.asDiagonal() * svd.matrixV().transpose();
  covariance.setZero();
  for (std::size_t a = 0; a < free_parameters.size(); ++a) {
    for (std::size_t b = 0; b < free_parameters.size(); ++b)
      covariance(free_parameters[a], free_parameters[b]) =
          c(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b));
  }
  return covariance.allFinite();
}

template <int Dim>
ParameterUncertainty<Dim> uncertainty_of(const CeresRun& run, FitKind kind, double residual_variance,
                                         const RefinementFrame<Dim>& frame, std::string& problem_text) {
  constexpr int P = kInstrumentParameters<Dim>;
  Eigen::Matrix<double, P, P, Eigen::RowMajor> c;
  ParameterUncertainty<Dim> u;
  bool defined = false;
  if (run.jacobian) {
    // The same numbers as ceres::Covariance below, from the Jacobian of the final point the cost already holds:
    // no further pass over the samples, and none of Ceres' evaluation set-up.
    std::vector<int> free_parameters;
    for (int k = 0; k < P; ++k) {
      const bool angle = k >= Dim && k < kShapeParameters<Dim>;
      if (!(angle && kind == FitKind::kDiagonal)) free_parameters.push_back(k);
    }
    Eigen::MatrixXd jacobian;
    defined = run.jacobian(run.theta, jacobian) && covariance_from_jacobian<P>(jacobian, free_parameters, c);
  } else {
    ceres::Covariance::Options options;
    options.algorithm_type = run.schur ? ceres::SPARSE_QR : ceres::DENSE_SVD;
    options.null_space_rank = run.schur ? 0 : -1;  // dense: drop directions the data do not determine, do not fail
    options.num_threads = 1;
    ceres::Covariance covariance(options);
    const std::vector<std::pair<const double*, const double*>> blocks = {{run.theta, run.theta}};
    defined = covariance.Compute(blocks, run.problem) &&
              covariance.GetCovarianceBlock(run.theta, run.theta, c.data()) && c.allFinite();
  }
  if (!defined) {
    problem_text = "the covariance is not defined: the data do not determine every parameter";
    return u;
  }
  const ParameterVector<Dim> sd = (c.diagonal() * residual_variance).cwiseMax(0.0).cwiseSqrt();
  // C' = C F / scale in the frame (W' = W scale / F), o' = (o - centre) / scale; residuals in units of F.
  u.scale_factors = sd.template head<Dim>() * (frame.scale / frame.field_norm);
  for (int k = 0; k < Dim * (Dim - 1) / 2; ++k) u.nonorthogonality_deg(k) = rad_to_deg(sd(Dim + k));
  u.offset = sd.template tail<Dim>() * frame.scale;
  u.residual_sigma = std::sqrt(residual_variance) * frame.field_norm;
  return u;
}

}  // namespace

template <int Dim>
ParameterVector<Dim> initial_parameters(const Calibration<Dim>& start, FitKind kind) {
  ParameterVector<Dim> theta = parameters_of<Dim>(start);
  if (kind == FitKind::kDiagonal) theta.template segment<Dim*(Dim - 1) / 2>(Dim).setZero();
  return theta;
}

template <int Dim>
double start_gain(const Calibration<Dim>& normalised_start) {
  return std::pow(std::abs(normalised_start.compensation_matrix.determinant()), 1.0 / Dim);
}

template <int Dim>
CeresRun describe_run(const SolverInput<Dim>& input, double* theta) {
  CeresRun run;
  run.theta = theta;
  const int fixed_angles = input.kind == FitKind::kDiagonal ? Dim * (Dim - 1) / 2 : 0;
  run.residual_dof = static_cast<int>(input.samples.cols()) - kInstrumentParameters<Dim> + fixed_angles;
  run.initialisation = input.values.text("init");
  run.loss_name = input.values.text("loss");
  return run;
}

template <int Dim>
SolverSummary<Dim> run_ceres(CeresRun& run, const SolverInput<Dim>& input, const RefinementFrame<Dim>& frame) {
  constexpr int P = kInstrumentParameters<Dim>;
  if (input.kind == FitKind::kDiagonal) {
    std::vector<int> angles;
    for (int k = Dim; k < kShapeParameters<Dim>; ++k) angles.push_back(k);
    run.theta_manifold = std::make_unique<ceres::SubsetManifold>(P, angles);
    run.problem->SetManifold(run.theta, run.theta_manifold.get());
  }
  ceres::Solver::Options options;
  options.linear_solver_type = run.schur ? ceres::DENSE_SCHUR : ceres::DENSE_NORMAL_CHOLESKY;
  const RefinementOptions typed = refinement_options(input.values, input.options);
  options.max_num_iterations = typed.max_iterations;
  options.function_tolerance = RefinementOptions::kFunctionTolerance;
  options.gradient_tolerance = RefinementOptions::kGradientTolerance;
  options.parameter_tolerance = typed.parameter_tolerance;
  options.num_threads = 1;  // the same bytes whatever the machine
  options.logging_type = ceres::SILENT;
  if (run.schur) {
    // Bundle-adjustment style: the per-sample directions first, then theta (the Schur complement is P x P).
    auto* ordering = new ceres::ParameterBlockOrdering;
    std::vector<double*> blocks;
    run.problem->GetParameterBlocks(&blocks);
    for (double* block : blocks) ordering->AddElementToGroup(block, block == run.theta ? 1 : 0);
    options.linear_solver_ordering.reset(ordering);
  }
  ceres::Solver::Summary ceres_summary;
  ceres::Solve(options, run.problem, &ceres_summary);

  SolverSummary<Dim> summary;
  summary.iterations = static_cast<int>(ceres_summary.iterations.size()) - 1;
  RefinementReport report;
  report.initialisation = run.initialisation;
  report.termination = ceres::TerminationTypeToString(ceres_summary.termination_type);
  report.iterations = summary.iterations;
  const double cost_unit = frame.field_norm * frame.field_norm;  // Ceres' costs are in units of F^2
  report.initial_cost = ceres_summary.initial_cost * cost_unit;
  report.final_cost = ceres_summary.final_cost * cost_unit;
  report.loss = run.loss_name;
  report.loss_scale = run.loss_scale;
  report.brief_report = ceres_summary.BriefReport();
  for (const auto& it : ceres_summary.iterations) {
    if (it.iteration > 0) summary.history.push_back({it.step_norm, 0.0});
  }
  summary.refinement = report;
  summary.diagnostics.emplace_back("residual_evaluations", ceres_summary.num_residual_evaluations);
  summary.diagnostics.emplace_back("jacobian_evaluations", ceres_summary.num_jacobian_evaluations);
  switch (ceres_summary.termination_type) {
    case ceres::CONVERGENCE:
      summary.status = SolverStatus::kConverged;
      break;
    case ceres::NO_CONVERGENCE:
      summary.status = SolverStatus::kNoConvergence;
      summary.message = fmt::format("no convergence in {} iterations", summary.iterations);
      break;
    default:
      summary.status = SolverStatus::kNumericalFailure;
      summary.message = fmt::format("Ceres failed: {}", ceres_summary.message);
      return summary;
  }
  const InstrumentBlock<Dim> block(run.theta);
  // A negative s_i flips an axis: W^T W is the same, so it is the same calibration (the output is canonical).
  if (!(block.distortion.diagonal().cwiseAbs().minCoeff() > 0.0) || !block.compensation.allFinite()) {
    summary.status = SolverStatus::kNumericalFailure;
    summary.message = "a scale factor went to zero: the data do not determine the calibration";
    return summary;
  }
  Calibration<Dim> normalised;
  normalised.compensation_matrix = block.compensation;
  normalised.offset = Eigen::Map<const Vector<Dim>>(run.theta + kShapeParameters<Dim>);
  summary.calibration = frame.to_raw(normalised);
  if (typed.uncertainty && run.residual_dof > 0) {
    const double variance = 2.0 * ceres_summary.final_cost / run.residual_dof;
    std::string why;
    const ParameterUncertainty<Dim> u = uncertainty_of<Dim>(run, input.kind, variance, frame, why);
    if (why.empty()) {
      summary.uncertainty = u;
    } else {
      summary.diagnostics.emplace_back("uncertainty_unavailable", 1.0);
    }
  }
  return summary;
}

template struct InstrumentBlock<2>;
template struct InstrumentBlock<3>;
template struct RefinementFrame<2>;
template struct RefinementFrame<3>;
template SolverSummary<2> initial_calibration<2>(const SolverInput<2>&, const Solver*, RefinementFrame<2>&);
template SolverSummary<3> initial_calibration<3>(const SolverInput<3>&, const Solver*, RefinementFrame<3>&);
template double start_gain<2>(const Calibration<2>&);
template double start_gain<3>(const Calibration<3>&);
template CeresRun describe_run<2>(const SolverInput<2>&, double*);
template CeresRun describe_run<3>(const SolverInput<3>&, double*);
template ParameterVector<2> initial_parameters<2>(const Calibration<2>&, FitKind);
template ParameterVector<3> initial_parameters<3>(const Calibration<3>&, FitKind);
template SolverSummary<2> run_ceres<2>(CeresRun&, const SolverInput<2>&, const RefinementFrame<2>&);
template SolverSummary<3> run_ceres<3>(CeresRun&, const SolverInput<3>&, const RefinementFrame<3>&);

}  // namespace magbench
