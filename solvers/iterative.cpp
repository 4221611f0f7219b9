#include "magbench/solvers/iterative.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <algorithm>
#include <climits>
#include <cmath>
#include <optional>

#include "magbench/solvers/algebraic.hpp"
#include "magbench/solvers/buffer.hpp"

namespace magbench {
namespace {

struct Settings {
  bool literal_update = false;
  bool stream = false;
  int window_size = 20;
  bool strict = false;
  bool sample_space = false;
  int max_iterations = 200;
  double tolerance = 1e-10;
};

// The unknowns X of eq. (14) are the quadric coefficients of phi without the constant: [1 - Q_jj, -Q_jl,
// L_j], each design row being [x_j^2, 2 x_j x_l, 2 x_j]. The fit kind restricts them like the quadric fits.
template <int Dim>
SmallMatrix unknowns_basis(FitKind kind) {
  const SmallMatrix basis = fit_basis<Dim>(kind);
  return basis.topLeftCorner(basis.rows() - 1, basis.cols() - 1);
}

// Design row of eq. (14) for one corrected sample x (in units of the field, so the target is |x|^2 - 1).
template <int Dim>
Eigen::Matrix<double, kQuadricSize<Dim> - 1, 1> design_row(const Vector<Dim>& x) {
  Eigen::Matrix<double, kQuadricSize<Dim> - 1, 1> row;
  int k = 0;
  for (int j = 0; j < Dim; ++j) row(k++) = x(j) * x(j);
  for (int j = 0; j < Dim; ++j) {
    for (int l = j + 1; l < Dim; ++l) row(k++) = 2.0 * x(j) * x(l);
  }
  for (int j = 0; j < Dim; ++j) row(k++) = 2.0 * x(j);
  return row;
}

// The RMS distance of the first q samples from their mean (1 when they coincide).
template <int Dim>
double window_radius(const Samples<Dim>& y, Eigen::Index q) {
  const auto window = y.leftCols(q);
  const Vector<Dim> mean = window.rowwise().mean();
  const double radius = std::sqrt((window.colwise() - mean).squaredNorm() / static_cast<double>(q));
  return radius > 0.0 ? radius : 1.0;
}

template <int Dim>
class Iteration {
 public:
  // unit: the iteration's unit of length, given by a stream (IterativeWindowStream); by default its own.
  Iteration(const SolverInput<Dim>& input, const Settings& settings, std::optional<double> unit = std::nullopt)
      : y_(input.samples),
        // The consistent update runs in units of the data's own radius (the RMS distance from their mean),
        // so that C_0 = I starts at the right size whatever the reference, and Solver::run scales W to the
        // reference after: in units of a reference far from the readings' size (1e158, or 1e-100, against
        // 50) |x|^2 of eq. (9) started 1e-312 or 1e202 away and ended in a false convergence or an overflow.
        // window=stream takes the radius of its first window, which a stream knows when its iteration starts
        // (IterativeWindowStream; the answer does not depend on the unit from the first positive-definite
        // step on, but before it W = I does, and an ill-conditioned window amplifies the rounding).
        // The literal eq. (7) update is not scale-free (docs/algorithms.md#iterative): it keeps the paper's units.
        field_(settings.literal_update ? input.options.field_norm.value_or(1.0)
               : unit                  ? *unit
               : settings.stream       ? window_radius<Dim>(input.samples, std::min<Eigen::Index>(settings.window_size,
                                                                                            input.samples.cols()))
                                       : input.moments.scale),
        settings_(settings),
        basis_(unknowns_basis<Dim>(input.kind)),
        moments_(input.moments) {
    if (!settings.sample_space && !settings.stream) scatter_ = quadric_scatter<Dim>(moments_);
  }

  enum class Step { kContinue, kConverged, kFailed };

  // Steps 3-10, one iteration on the samples of iteration k: c, b and the summary updated.
  Step step(Matrix<Dim>& c, Vector<Dim>& b, int k, SolverSummary<Dim>& summary) const {
    SmallVector x;
    if (!solve_increment(c, b, k, x)) return failed(summary, "the least-squares problem of eq. (15) is singular");
    // Step 6: Q and L from X (unknowns in units of the field).
    Matrix<Dim> q;
    Vector<Dim> l;
    double unused = 0.0;
    QuadricVector<Dim> theta = QuadricVector<Dim>::Zero();
    theta.template head<kQuadricSize<Dim> - 1>() = in_basis(basis_, x);
    split_quadric<Dim>(theta, q, l, unused);
    q = Matrix<Dim>::Identity() - q;
    // The linear unknowns are L itself (design columns 2 x_j).
    const Eigen::SelfAdjointEigenSolver<Matrix<Dim>> eig(q);
    const Vector<Dim> d = eig.eigenvalues();
    if (!(d.cwiseAbs().minCoeff() > 1e-14 * d.cwiseAbs().maxCoeff()))
      return failed(summary, "the increment matrix Q is singular");
    // Step 7: b_inc = Q^{-1} L, through the eigendecomposition.
    const Vector<Dim> b_inc_unit = eig.eigenvectors() * (eig.eigenvectors().transpose() * l).cwiseQuotient(d);
    Matrix<Dim> c_inc = Matrix<Dim>::Identity();
    const bool centre_only = !(d.minCoeff() > 0.0);
    if (!centre_only) {
      // Step 8, eq. (17): C_inc = V D^{-1/2} V^T (the square root: with D itself the update overshoots).
      c_inc = eig.eigenvectors() * d.cwiseSqrt().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
    } else if (settings_.strict) {
      return failed(summary,
                    fmt::format("the increment matrix Q is not positive definite (eigenvalues {:.3g} .. {:.3g}) "
                                "at iteration {}: the centre guess lies outside the data ellipsoid, as when "
                                "the hard iron exceeds the field; the paper's algorithm stops here",
                                d.minCoeff(), d.maxCoeff(), k + 1));
    }
    // Step 9: the offset update uses the previous C (consistent), or adds b_inc as eq. (7) prints it.
    const Vector<Dim> b_inc = field_ * b_inc_unit;
    b += settings_.literal_update ? b_inc : Vector<Dim>(c * b_inc);
    c = c * c_inc;
    const double increment = (c_inc - Matrix<Dim>::Identity()).norm();
    const double offset_increment = b_inc_unit.norm();
    summary.history.push_back({increment, offset_increment});
    summary.iterations = k + 1;
    if (!c.allFinite() || !b.allFinite()) return failed(summary, "the iteration diverged (non-finite C or b)");
    // Step 10. A centre-only step that no longer moves the centre means the data, centred, still do
    // not give a positive-definite Q: they do not lie on an ellipsoid.
    if (centre_only && offset_increment < settings_.tolerance) {
      return failed(summary, fmt::format("the increment matrix Q stays indefinite (eigenvalues {:.3g} .. {:.3g}) with "
                                         "the centre in place: the data do not lie on an ellipsoid",
                                         d.minCoeff(), d.maxCoeff()));
    }
    if (!centre_only && increment < settings_.tolerance && offset_increment < settings_.tolerance) {
      summary.status = SolverStatus::kConverged;
      return Step::kConverged;
    }
    summary.status = SolverStatus::kNoConvergence;
    return Step::kContinue;
  }

  // Step 11: corrected = C^{-1} (raw - b); the message of an iteration that has not converged.
  void finish(const Matrix<Dim>& c, const Vector<Dim>& b, SolverSummary<Dim>& summary) const {
    if (summary.status == SolverStatus::kNoConvergence && !summary.history.empty()) {
      summary.message = fmt::format(
          "no convergence to {:.3g} in {} iterations (last |C_inc - I| = {:.3g}, "
          "|b_inc| / field = {:.3g})",
          settings_.tolerance, summary.iterations, summary.history.back().increment_norm,
          summary.history.back().offset_increment);
    }
    const Eigen::PartialPivLU<Matrix<Dim>> lu(c);
    summary.calibration.compensation_matrix = lu.solve(Matrix<Dim>::Identity());
    summary.calibration.offset = b;
    summary.calibration.field_norm = field_;
  }

  SolverSummary<Dim> run() const {
    SolverSummary<Dim> summary;
    Matrix<Dim> c = Matrix<Dim>::Identity();  // step 1: C_0 = I, b_0 = 0, as the paper does
    Vector<Dim> b = Vector<Dim>::Zero();
    for (int k = 0; k < settings_.max_iterations; ++k) {
      const Step s = step(c, b, k, summary);
      if (s == Step::kFailed) return summary;
      if (s == Step::kConverged) break;
    }
    finish(c, b, summary);
    return summary;
  }

 private:
  static Step failed(SolverSummary<Dim>& summary, std::string message) {
    summary.status = SolverStatus::kNumericalFailure;
    summary.message = std::move(message);
    return Step::kFailed;
  }

  // Steps 3-5: X = argmin |A X - E| for the samples of iteration k, corrected by the current (C, b).
  bool solve_increment(const Matrix<Dim>& c, const Vector<Dim>& b, int k, SmallVector& x) const {
    const Eigen::PartialPivLU<Matrix<Dim>> lu(c);
    if (settings_.stream || settings_.sample_space) {
      const Eigen::Index n = y_.cols();
      const Eigen::Index q = settings_.stream ? std::min<Eigen::Index>(settings_.window_size, n) : n;
      const Eigen::Index start = settings_.stream ? (static_cast<Eigen::Index>(k) * q) % n : 0;
      Eigen::MatrixXd a(q, basis_.cols());
      Eigen::VectorXd e(q);
      for (Eigen::Index i = 0; i < q; ++i) {
        const Vector<Dim> xi = lu.solve(Vector<Dim>(y_.col((start + i) % n) - b)) / field_;  // eq. (9), solved
        a.row(i) = design_row<Dim>(xi).transpose() * basis_;
        e(i) = xi.squaredNorm() - 1.0;  // eq. (8)
      }
      const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
      if (qr.rank() < a.cols()) return false;
      x = qr.solve(e);
      return x.allFinite();
    }
    // The corrected samples are an affine map of the normalised ones: x = a u + t. Their scatter is
    // T S T^T, and A^T A, A^T E are blocks of it (design rows are phi(x) without the constant, with the
    // linear entries doubled).
    const Matrix<Dim> a = lu.solve(Matrix<Dim>::Identity() * (moments_.scale / field_));
    const Vector<Dim> t = lu.solve(Vector<Dim>(moments_.centre - b)) / field_;
    const QuadricMatrix<Dim> map = affine_quadric_map<Dim>(a, t);
    // Coefficient by coefficient (lazyProduct): Eigen's general product packs and blocks these fixed 10 x 10
    // (3-D) matrices as for large ones, which at this size costs more than the arithmetic.
    const QuadricMatrix<Dim> mapped = map.lazyProduct(scatter_);
    const QuadricMatrix<Dim> sx = mapped.lazyProduct(map.transpose());
    constexpr int m = kQuadricSize<Dim> - 1;
    Eigen::Matrix<double, m, 1> doubling = Eigen::Matrix<double, m, 1>::Ones();
    doubling.template tail<Dim>().setConstant(2.0);
    const QuadricVector<Dim> target =
        join_quadric<Dim>(Matrix<Dim>::Identity(), Vector<Dim>::Zero(), -1.0);  // |x|^2 - 1
    const Eigen::Matrix<double, m, m> design_scatter =
        doubling.asDiagonal() * sx.template topLeftCorner<m, m>() * doubling.asDiagonal();
    const Eigen::Matrix<double, m, 1> design_target =
        doubling.asDiagonal() * sx.template topRows<m>().lazyProduct(target);
    const SmallMatrix ata = reduced_scatter(basis_, design_scatter);
    const SmallVector ate = in_basis(basis_.transpose(), design_target);
    const Eigen::LDLT<SmallMatrix> ldlt(ata);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
    x = ldlt.solve(ate);
    return x.allFinite();
  }

  const Samples<Dim>& y_;
  double field_;
  Settings settings_;
  SmallMatrix basis_;
  const Moments<Dim>& moments_;
  QuadricMatrix<Dim> scatter_;
};

Settings settings_from(const SolverOptions& options, const OptionValues& values) {
  const IterativeOptions typed = typed_options(constant_option_table<IterativeOptions>(), values, options);
  Settings s;
  s.literal_update = typed.update == IterativeOptions::Update::kLiteral;
  s.stream = typed.window == IterativeOptions::Window::kStream;
  s.window_size = typed.window_size;
  s.strict = typed.strict;
  s.sample_space = typed.space == IterativeOptions::Space::kSamples;
  s.max_iterations = typed.max_iterations.value_or(options.max_iterations);
  s.tolerance = typed.increment_tolerance.value_or(options.tolerance);
  return s;
}

}  // namespace

OptionTable<IterativeOptions> IterativeOptions::table() {
  using O = IterativeOptions;
  OptionTable<O> table;
  table
      .choice("update", &O::update, {"consistent", "literal"},
              "offset update: b += C b_inc (consistent) or b += b_inc (eq. 7 literal)")
      .choice("window", &O::window, {"all", "stream"},
              "samples per iteration: all, or a new window of window_size consecutive ones")
      .integer("window_size", &O::window_size, 10, 1e9, "q, the stream window (the paper: more than 9)")
      .choice("strict", &O::strict, {"off", "on"},
              "on: fail when Q is not positive definite, as the paper; off: centre-only step")
      .choice("space", &O::space, {"moments", "samples"},
              "window=all computed on the one-pass moments, or sample by sample")
      .integer("max_iterations", &O::max_iterations, 1, 1e9, "iteration cap (default: SolverOptions, 200)", "default")
      .real("tolerance", &O::increment_tolerance, 0, 1,
            "stop when |C_inc - I|_F and |b_inc|/field are below (default 1e-10)", "default");
  return table;
}

std::string IterativeSolver::streaming_refusal(const OptionValues& values) const {
  // window=stream fits iteration k on the k-th window of the recording, cycling over it (its answer depends on
  // which samples came when, and re-reads them), space=samples corrects every sample each iteration: neither
  // is a function of the moments. The default (window=all, space=moments) iterates on the moments only.
  const IterativeOptions typed = constant_option_table<IterativeOptions>().read(values);
  if (typed.window == IterativeOptions::Window::kStream) {
    return "iterative with window=stream fits each iteration on a window of samples, not on moments: track runs it "
           "on the stream's own windows (IterativeWindowStream), not on moments updated per sample";
  }
  if (typed.space == IterativeOptions::Space::kSamples) {
    return "iterative with space=samples corrects every sample at every iteration: track streams space=moments";
  }
  return {};
}

template <int Dim>
bool IterativeWindowStream<Dim>::applies(const SolverOptions& options) {
  const IterativeSolver solver;
  try {
    const OptionValues values =
        OptionValues::parse(solver.accepted_option_specs(), options.method_options, solver.name());
    return IterativeOptions::table().read(values).window == IterativeOptions::Window::kStream;
  } catch (const InputError&) {
    return false;  // the moments' path reports the bad option
  }
}

template <int Dim>
IterativeWindowStream<Dim>::IterativeWindowStream(SolverOptions options) : options_(std::move(options)) {
  const IterativeSolver solver;
  values_ = OptionValues::parse(solver.accepted_option_specs(), options_.method_options, solver.name());
  const EmbeddedSettings embedded = embedded_settings(values_, options_.method_options);
  if (embedded.buffer_samples > 0 || embedded.precision != Precision::kDouble) {
    throw InputError(
        "the embedded options (buffer, precision=float) emulate a firmware's batch; they do not apply to a "
        "stream");
  }
  kind_ = options_.fit_kind.value_or(solver.fit_kinds().front());
  const IterativeOptions typed = IterativeOptions::table().read(values_);
  window_size_ = typed.window_size;
  if (typed.max_iterations) max_iterations_ = *typed.max_iterations;
  window_.resize(Dim, window_size_);
}

template <int Dim>
void IterativeWindowStream<Dim>::update(const Vector<Dim>& sample) {
  ++samples_;
  window_.col(filled_++) = sample;
  if (filled_ < window_size_) return;
  filled_ = 0;
  if (state_.status == SolverStatus::kNumericalFailure) return;  // failed for good, as the batch stops
  if (max_iterations_ >= 0 && state_.iterations >= max_iterations_) return;
  if (unit_ == 0.0) unit_ = window_radius<Dim>(window_, window_size_);  // the first window's, as the batch's unit
  const Moments<Dim> moments;                                           // not read by window=stream
  const SolverInput<Dim> input{window_, moments, options_, values_, kind_};
  // The window is the whole of Iteration's samples, so its iteration k reads it from its start.
  const Iteration<Dim> iteration(input, settings_from(options_, values_), unit_);
  state_.history.clear();
  state_.message.clear();
  iteration.step(c_, b_, static_cast<int>(std::min<long long>(state_.iterations, INT_MAX - 1)), state_);
}

template <int Dim>
SolverSummary<Dim> IterativeWindowStream<Dim>::current() const {
  SolverSummary<Dim> summary = state_;
  summary.fit_kind = kind_;
  summary.samples = static_cast<int>(std::min<long long>(samples_, INT_MAX));
  if (summary.iterations == 0 && summary.status != SolverStatus::kNumericalFailure) {
    summary.status = SolverStatus::kInvalidInput;
    summary.message = fmt::format("no complete window of {} samples yet", window_size_);
    return summary;
  }
  if (summary.status == SolverStatus::kNumericalFailure) return summary;
  const Moments<Dim> moments;
  const SolverInput<Dim> input{window_, moments, options_, values_, kind_};
  Iteration<Dim>(input, settings_from(options_, values_), unit_).finish(c_, b_, summary);
  // The scale of W as Solver::solve gives it (solver.cpp, solve_checked): the reference field, or unit det.
  Calibration<Dim>& cal = summary.calibration;
  const double det = cal.compensation_matrix.determinant();
  if (std::isfinite(det) && det != 0.0) {
    const double factor =
        options_.field_norm ? *options_.field_norm / cal.field_norm : std::pow(std::abs(det), -1.0 / Dim);
    cal.compensation_matrix *= factor;
    cal.field_norm *= factor;
  }
  if (!cal.compensation_matrix.allFinite() || !cal.offset.allFinite() || !std::isfinite(cal.field_norm) ||
      !(cal.field_norm > 0.0) || !(std::abs(det) > 0.0)) {
    summary.status = SolverStatus::kNumericalFailure;
    summary.message = "the iteration produced a singular or non-finite calibration";
    summary.calibration = Calibration<Dim>{};
    return summary;
  }
  return in_canonical_form(std::move(summary), options_.canonical_form);  // as Solver::solve answers
}

template class IterativeWindowStream<2>;
template class IterativeWindowStream<3>;

SolverSummary<3> IterativeSolver::solve_spatial(const SolverInput<3>& input) const {
  return Iteration<3>(input, settings_from(input.options, input.values)).run();
}

SolverSummary<2> IterativeSolver::solve_planar(const SolverInput<2>& input) const {
  return Iteration<2>(input, settings_from(input.options, input.values)).run();
}

}  // namespace magbench
