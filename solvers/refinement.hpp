// What the two nonlinear solvers on Ceres (ceres, ml) share: the paper's instrument parameter block,
// the start from a linear solver, the robust loss, and the report and uncertainty read off Ceres.
//
// The parameter block (docs/algorithms.md (A.36)) is minimal and identifiable: C = S N upper triangular
// with a positive diagonal, W = C^{-1}, theta as models/instrument_parameters.hpp defines it.
// The solvers work in the normalised coordinates of the moment pass, y' = (y - centre) / scale, so that
// raw counts far from the origin do not ruin the conditioning; there C' = C / scale, o' = (o - centre) / scale.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "magbench/models/instrument_parameters.hpp"
#include "magbench/solvers/solver.hpp"

namespace ceres {
class LossFunction;
class Manifold;
class Problem;
}  // namespace ceres

namespace magbench {

// The options both refinements on Ceres take (CeresOptions, MlOptions; docs/options.md), and their stopping
// test, which travels as SolverOptions::tolerance and max_iterations (set_method_options sets them). F is
// the unit of the residuals: the reference field, or the start's fitted radius.
struct RefinementOptions {
  enum class Loss { kNone, kHuber, kCauchy, kSoftL1 };

  // --opt init: the start, a registered solver's name (its calibration; not a firmware emulation, not the
  // refinement itself) or "identity" (W = g I, g putting the RMS magnitude at F, o = 0).
  std::string init = "als";
  // --opt loss: the robust loss rho(r^2) on each sample's residual r (Ceres' HuberLoss, CauchyLoss,
  // SoftLOneLoss), against outliers; none: least squares.
  Loss loss = Loss::kNone;
  // --opt loss_scale: where the loss starts to discount, field units. nullopt ("auto"): 1.345 (cauchy:
  // 2.385) times the robust spread 1.4826 median |r| of the start's residuals.
  std::optional<double> loss_scale;
  // --opt uncertainty: the parameters' standard deviations from ceres::Covariance (ParameterUncertainty).
  bool uncertainty = true;
  // SolverOptions::tolerance, Ceres' parameter_tolerance: stop when |dx| <= (|x| + tol) tol for the step dx
  // of the parameters x (the normalised frame's s, angles in radians, o / scale).
  double parameter_tolerance = kDefaultTolerance;
  // SolverOptions::max_iterations, Ceres' max_num_iterations.
  int max_iterations = kDefaultMaxIterations;
  // Ceres' other two tests, fixed: stop when |d cost| / cost <= kFunctionTolerance, or when
  // max_i |x_i - Project(Plus(x, -g))_i| <= kGradientTolerance (g the gradient; absolute, hence the frame).
  static constexpr double kFunctionTolerance = 1e-14;
  static constexpr double kGradientTolerance = 1e-16;

  bool operator==(const RefinementOptions&) const = default;
};

// The starts init may name for the refinement `solver_name` among `solvers`: those that work in any units,
// but not itself, then "identity".
std::vector<std::string> refinement_starts(const std::vector<std::unique_ptr<const Solver>>& solvers,
                                           const std::string& solver_name);

// The refinement fields of a CeresOptions or MlOptions table (`starts`: init's choices).
template <class T>
OptionTable<T>& add_refinement_options(OptionTable<T>& table, std::vector<std::string> starts) {
  table
      .choice("init", &T::init, std::move(starts),
              "the start: a registered solver's calibration, or identity: W = g I (g putting the RMS magnitude at "
              "the field), o = 0")
      .choice("loss", &T::loss, {"none", "huber", "cauchy", "soft_l1"},
              "robust loss on each sample's residual, against outliers")
      .real("loss_scale", &T::loss_scale, 1e-300, 1e300,
            "where the robust loss starts to discount, field units (auto: 1.345 x, 2.385 x for cauchy, the robust "
            "spread of the start's residuals)",
            "auto")
      .choice("uncertainty", &T::uncertainty, {"on", "off"}, "parameter standard deviations from ceres::Covariance")
      .common_stopping_test(&T::parameter_tolerance, "parameter_tolerance", &T::max_iterations, "max_iterations");
  return table;
}

// The refinement options of a solve (its checked values and the common stopping test).
RefinementOptions refinement_options(const OptionValues& values, const SolverOptions& options);

template <int Dim>
using ShapeJacobian = Eigen::Matrix<double, kShapeParameters<Dim>, kShapeParameters<Dim>>;

// Row and column of the k-th upper-triangular entry of C, row by row: (0,0) (0,1) (0,2) (1,1) (1,2) (2,2).
template <int Dim>
constexpr int upper_row(int k) {
  int row = 0;
  for (int width = Dim; k >= width; --width, ++row) k -= width;
  return row;
}
template <int Dim>
constexpr int upper_col(int k) {
  int row = 0;
  for (int width = Dim; k >= width; --width, ++row) k -= width;
  return row + k;
}

// C, W = C^{-1} and the Jacobian of C's upper entries over (scale factors, angles) at one theta.
template <int Dim>
struct InstrumentBlock {
  Matrix<Dim> distortion = Matrix<Dim>::Identity();    // C
  Matrix<Dim> compensation = Matrix<Dim>::Identity();  // W
  ShapeJacobian<Dim> jacobian = ShapeJacobian<Dim>::Identity();

  InstrumentBlock() = default;
  explicit InstrumentBlock(const double* theta);
};

// The solver's normalised coordinates, y' = (y - centre) / scale, with W' scaled so that the field is 1:
// residuals, costs and the parameters are numbers of order one whatever the unit of the readings, so that
// Ceres' tolerances (its gradient tolerance is absolute) stop it at the same optimum in tesla and in counts.
template <int Dim>
struct RefinementFrame {
  Vector<Dim> centre = Vector<Dim>::Zero();
  double scale = 1.0;
  double field_norm = 1.0;  // F, the unit of the residuals: the reference field, or the start's fitted radius

  Calibration<Dim> to_normalised(const Calibration<Dim>& raw) const;
  Calibration<Dim> to_raw(const Calibration<Dim>& normalised) const;
};

// The start: the calibration of `start`, the solver --opt init names (nullptr for init=identity: the identity
// with zero offset), in normalised coordinates with W scaled to the frame's field. Fills `frame`. On failure
// returns a summary with the reason; on success one with status kConverged.
template <int Dim>
SolverSummary<Dim> initial_calibration(const SolverInput<Dim>& input, const Solver* start, RefinementFrame<Dim>& frame);

// The robust loss named by --opt loss (nullptr for "none"), for residuals in units of the field F, at --opt
// loss_scale (field units) or, for "auto", at the conventional multiple (95 % efficiency) of a robust spread
// (1.4826 x median |r|) of the start's residuals. loss_scale is set in field units.
std::unique_ptr<ceres::LossFunction> make_loss(const OptionValues& values, const std::vector<double>& start_residuals,
                                               double field_norm, double& loss_scale);

// theta of the start, with the angles zeroed for a diagonal fit.
template <int Dim>
ParameterVector<Dim> initial_parameters(const Calibration<Dim>& start, FitKind kind);

// |det W'|^{1/Dim} of the start: the constant that puts residuals measured in normalised raw units into units
// of the field.
template <int Dim>
double start_gain(const Calibration<Dim>& normalised_start);

// A Ceres problem (which must not own manifolds) whose parameter block theta is normalised, and what the
// summary says about it.
struct CeresRun {
  ceres::Problem* problem = nullptr;
  double* theta = nullptr;
  int residual_dof = 0;  // residuals minus free parameters
  bool schur = false;    // eliminate the other parameter blocks first (the ml solver)
  std::string initialisation;
  std::string loss_name;
  double loss_scale = 0.0;
  std::unique_ptr<ceres::Manifold> theta_manifold;  // set by run_ceres for a diagonal fit
  // When set: the Jacobian (rows x P) at theta of residuals equivalent to the problem's (the same J^T J), which
  // the uncertainty then inverts directly instead of asking ceres::Covariance to evaluate the problem again.
  std::function<bool(const double* theta, Eigen::MatrixXd& jacobian)> jacobian;
};
// The run's description for theta: its residual degrees of freedom (N minus the free parameters), start and loss.
template <int Dim>
CeresRun describe_run(const SolverInput<Dim>& input, double* theta);
// Runs Ceres, fixing the angles for a diagonal fit, and turns its result into the summary: status,
// calibration in raw units, the refinement report and, when asked, the uncertainty: the pseudo-inverse of
// J^T J (run.jacobian, or ceres::Covariance) scaled by the residual variance.
template <int Dim>
SolverSummary<Dim> run_ceres(CeresRun& run, const SolverInput<Dim>& input, const RefinementFrame<Dim>& frame);

// What the refinements on Ceres (ceres, ml) have in common as solvers: full and diagonal fits, 3-D and
// planar, a pass over the samples every iteration, and residuals that depend on W^T W and o only, so
// that the full fit's optimum rotates with the data (to the tolerance).
class RefinementSolver : public Solver {
 public:
  // The solvers a refinement may start from (--opt init), handed in by whoever makes it and read each time
  // they are needed: the registry hands in its own list (so that a solver registered later is a start too),
  // and the refinement looks nothing up by itself.
  using StartSolvers = std::function<const std::vector<std::unique_ptr<const Solver>>&()>;
  explicit RefinementSolver(StartSolvers starts) : starts_(std::move(starts)) {}

  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull, FitKind::kDiagonal}; }
  bool supports_planar() const override { return true; }
  bool reads_samples_once() const override { return false; }
  bool rotation_invariant(const OptionValues&, FitKind kind) const override { return kind == FitKind::kFull; }
  // Ceres runs in double: precision=float rounds the samples and the start's moments only.
  std::string float_precision_scope() const override;
  // Counted in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;

 protected:
  // What --opt init may name: the starts handed in (refinement_starts).
  std::vector<std::string> start_names() const { return refinement_starts(starts_(), name()); }
  // The solver --opt init names among the starts, or nullptr for identity.
  const Solver* start_solver(const OptionValues& values) const;

 private:
  StartSolvers starts_;
};

}  // namespace magbench
