#include "magbench/solvers/solver.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <stdexcept>
#include <string_view>

#include "magbench/models/units.hpp"
#include "magbench/solvers/buffer.hpp"

namespace magbench {

const char* fit_kind_name(FitKind kind) {
  switch (kind) {
    case FitKind::kOffsetOnly:
      return "eye";
    case FitKind::kDiagonal:
      return "diag";
    case FitKind::kFull:
      return "full";
  }
  return "?";
}

FitKind parse_fit_kind(const std::string& name) {
  if (name == "eye") return FitKind::kOffsetOnly;
  if (name == "diag") return FitKind::kDiagonal;
  if (name == "full" || name == "sym") return FitKind::kFull;
  throw InputError(fmt::format("--fit '{}': expected one of eye, diag, full (or sym)", name));
}

int fit_unknowns(FitKind kind, int dim) {
  switch (kind) {
    case FitKind::kOffsetOnly:
      return dim + 1;
    case FitKind::kDiagonal:
      return 2 * dim;
    case FitKind::kFull:
      return dim + dim * (dim + 1) / 2;
  }
  return 0;
}

const char* status_name(SolverStatus status) {
  switch (status) {
    case SolverStatus::kConverged:
      return "converged";
    case SolverStatus::kNoConvergence:
      return "no_convergence";
    case SolverStatus::kInvalidInput:
      return "invalid_input";
    case SolverStatus::kNumericalFailure:
      return "numerical_failure";
  }
  return "?";
}

const char* canonical_form_name(CanonicalForm form) {
  return form == CanonicalForm::kSymmetric ? "symmetric" : "upper";
}

template <int Dim>
std::string SolverSummary<Dim>::BriefReport() const {
  if (status == SolverStatus::kConverged || status == SolverStatus::kNoConvergence) {
    return fmt::format("{}: {} samples, {} fit, {} iteration{}, field {:.6g}", status_name(status), samples,
                       fit_kind_name(fit_kind), iterations, iterations == 1 ? "" : "s", calibration.field_norm);
  }
  return fmt::format("{}: {}", status_name(status), message);
}

namespace {

// A vector as [a, b, c], a matrix as its rows [[a, b], [c, d]], at full precision (as the JSON output).
std::string matrix_text(const Eigen::MatrixXd& m) {
  const auto row_text = [&m](Eigen::Index r) {
    std::vector<double> row(m.row(r).begin(), m.row(r).end());
    return fmt::format("[{:.17g}]", fmt::join(row, ", "));
  };
  if (m.cols() == 1 && m.rows() > 1) return matrix_text(m.transpose());
  if (m.rows() == 1) return row_text(0);
  std::vector<std::string> rows;
  for (Eigen::Index r = 0; r < m.rows(); ++r) rows.push_back(row_text(r));
  return fmt::format("[{}]", fmt::join(rows, ", "));
}

}  // namespace

template <int Dim>
std::string SolverSummary<Dim>::FullReport() const {
  std::string out = fmt::format("MagBench solver summary ({}-D)\n", Dim);
  const auto line = [&out](std::string_view key, const std::string& value) {
    out += fmt::format("  {:<22} {}\n", key, value);
  };
  line("status", status_name(status));
  if (!message.empty()) line("message", message);
  line("fit", fit_kind_name(fit_kind));
  line("samples", std::to_string(samples));
  line("iterations", std::to_string(iterations));
  line("wall time (s)", fmt::format("{:.6g}", wall_time_s));
  line("offset", matrix_text(calibration.offset));
  line("W", matrix_text(calibration.compensation_matrix));
  line("W form", canonical_form ? canonical_form_name(*canonical_form) : "as solved");
  line("field", fmt::format("{:.17g}", calibration.field_norm));
  line("history", fmt::format("{} record{}", history.size(), history.size() == 1 ? "" : "s"));
  if (!history.empty()) {
    line("last increment", fmt::format("{:.6g}", history.back().increment_norm));
    line("last offset increment", fmt::format("{:.6g}", history.back().offset_increment));
  }
  for (const auto& [key, value] : diagnostics) line(fmt::format("diagnostic {}", key), fmt::format("{:.17g}", value));
  if (refinement) {
    const RefinementReport& r = *refinement;
    line("refinement start", r.initialisation);
    line("termination", r.termination);
    line("refinement iterations", std::to_string(r.iterations));
    line("cost", fmt::format("{:.6g} -> {:.6g}", r.initial_cost, r.final_cost));
    line("loss", r.loss == "none" ? r.loss : fmt::format("{} (scale {:.6g})", r.loss, r.loss_scale));
    line("ceres", r.brief_report);
  }
  if (uncertainty) {
    const ParameterUncertainty<Dim>& u = *uncertainty;
    line("sigma offset", matrix_text(u.offset));
    line("sigma scale factors", matrix_text(u.scale_factors));
    line("sigma nonorth. (deg)", matrix_text(u.nonorthogonality_deg));
    line("residual sigma", fmt::format("{:.6g}", u.residual_sigma));
  }
  if (firmware) {
    const FirmwareReport& f = *firmware;
    line("firmware", f.units.empty() ? f.firmware : fmt::format("{} ({})", f.firmware, f.units));
    for (const auto& [key, value] : f.values) line(fmt::format("firmware {}", key), matrix_text(value));
    for (const auto& [key, count] : f.counts) line(fmt::format("firmware {}", key), std::to_string(count));
    for (const auto& [key, word] : f.words) line(fmt::format("firmware {}", key), word);
  }
  return out;
}

template <int Dim>
std::string check_samples(const Samples<Dim>& samples, FitKind kind, double degeneracy_ratio, Moments<Dim>& moments,
                          Precision precision, int threads) {
  static const char* const axis_names[] = {"x", "y", "z"};
  const auto non_finite = [&]() -> std::string {
    for (Eigen::Index i = 0; i < samples.cols(); ++i) {
      for (int j = 0; j < Dim; ++j) {
        if (!std::isfinite(samples(j, i))) {
          return fmt::format("sample {} has a non-finite {} value: remove it or fix the recording", i + 1,
                             axis_names[j]);
        }
      }
    }
    return {};
  };
  const int needed = fit_unknowns(kind, Dim);
  if (samples.cols() < needed) {
    if (std::string problem = non_finite(); !problem.empty()) return problem;
    return fmt::format(
        "{} samples are too few for a {} fit, which has {} unknowns: record at least {} (a few hundred "
        "over all orientations is typical)",
        samples.cols(), fit_kind_name(kind), needed, needed);
  }
  // The one pass over the data: the moments every solver works from, and the spread judged here.
  if (!normalised_moments<Dim>(samples, moments, precision, threads)) return non_finite();
  return check_moments<Dim>(moments, degeneracy_ratio);
}

template <int Dim>
std::string check_moments(const Moments<Dim>& moments, double degeneracy_ratio) {
  // Outside this band the fourth powers of the moment pass, or W^T W and det W after it, run out of
  // exponent range (measured: fits fail from 1e-77 and 1e103); no magnetometer reports such numbers.
  constexpr double kSmallest = 1e-30, kLargest = 1e30;
  if (!(moments.centre.cwiseAbs().maxCoeff() + moments.scale <= kLargest)) {
    return fmt::format(
        "readings reach {:.3g}: beyond about {:g} the calibration's arithmetic overflows; rescale "
        "them (calibrate --scale)",
        moments.centre.cwiseAbs().maxCoeff() + moments.scale, kLargest);
  }
  if (!(moments.scale > 1e-12 * moments.centre.norm())) {
    return "all samples are the same point: the sensor did not move, or its readings are stuck";
  }
  if (moments.scale < kSmallest) {
    return fmt::format(
        "the samples spread over only {:.3g}: below {:g} the calibration's arithmetic underflows; rescale "
        "the readings (calibrate --scale)",
        moments.scale, kSmallest);
  }
  const Eigen::SelfAdjointEigenSolver<Matrix<Dim>> eig(second_moments<Dim>(moments) / moments.count);
  // Spreads (standard deviations along the principal axes), largest first.
  const Vector<Dim> spread = eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().reverse();
  if (spread(1) < degeneracy_ratio * spread(0)) {
    return fmt::format(
        "samples lie along a line (spread ratio {:.3g}): the sensor must turn, not only move along "
        "one axis; rotate it through all orientations",
        spread(1) / spread(0));
  }
  if (Dim == 3 && spread(Dim - 1) < degeneracy_ratio * spread(0)) {
    return fmt::format(
        "samples span a plane (spread ratio {:.3g}): rotate the sensor about more axes, or use --planar "
        "for rotation in a horizontal plane",
        spread(Dim - 1) / spread(0));
  }
  return {};
}

const Solver::Declarations& Solver::DeclarationCache::get(const Solver& solver) const {
  std::call_once(once_, [&] {
    declarations_.fit_kinds = solver.fit_kinds();
    declarations_.defaults = OptionValues::parse(solver.accepted_option_specs(), {}, solver.name());
  });
  return declarations_;
}

const OptionValues& Solver::option_values(const SolverOptions& options, OptionValues& parsed) const {
  // Without --opt every key is at its default: the values read once (Declarations), nothing parsed.
  if (options.method_options.empty()) return declarations_.get(*this).defaults;
  parsed = OptionValues::parse(accepted_option_specs(), options.method_options, name());
  return parsed;
}

std::vector<OptionSpec> Solver::accepted_option_specs() const {
  std::vector<OptionSpec> specs = option_specs();
  for (OptionSpec& spec : embedded_option_specs()) specs.push_back(std::move(spec));
  return specs;
}

std::string Solver::float_precision_scope() const {
  return "samples rounded to float, the moment pass (sums, mean, variance, recentring) in float; the small "
         "algebra after it (at most 10x10) in double on the float moments";
}

std::optional<WorkingMemory> Solver::working_memory(int, Precision) const { return std::nullopt; }

// After the scale and the units, so that the result is the caller's (the CLI's former to_canonical of the
// summary, bit for bit).
template <int Dim>
SolverSummary<Dim> in_canonical_form(SolverSummary<Dim> summary, const std::optional<CanonicalForm>& form) {
  const bool usable = summary.status == SolverStatus::kConverged || summary.status == SolverStatus::kNoConvergence;
  if (!form || !usable) return summary;
  try {
    summary.calibration = to_canonical(summary.calibration, *form);
    summary.canonical_form = form;
  } catch (const std::invalid_argument&) {
  }
  return summary;
}
template SolverSummary<2> in_canonical_form<2>(SolverSummary<2>, const std::optional<CanonicalForm>&);
template SolverSummary<3> in_canonical_form<3>(SolverSummary<3>, const std::optional<CanonicalForm>&);

SolverSummary<3> Solver::solve(const Samples<3>& samples, const SolverOptions& options) const {
  return in_canonical_form(run<3>(samples, options), options.canonical_form);
}

SolverSummary<2> Solver::solve(const Samples<2>& samples, const SolverOptions& options) const {
  return in_canonical_form(run<2>(samples, options), options.canonical_form);
}

SolverSummary<3> Solver::solve_spatial(const SolverInput<3>&) const {
  SolverSummary<3> summary;
  summary.message = fmt::format("method '{}' has no 3-D version", name());
  return summary;
}

SolverSummary<2> Solver::solve_planar(const SolverInput<2>&) const {
  SolverSummary<2> summary;
  summary.message = fmt::format("method '{}' has no planar (2-D) version", name());
  return summary;
}

template <int Dim>
SolverSummary<Dim> Solver::run(const Samples<Dim>& samples, const SolverOptions& options) const {
  if (const char* units = working_units(); units != nullptr) {
    // A firmware emulation: solve in the firmware's units, report in the data's (Solver::working_units).
    SolverSummary<Dim> summary;
    summary.samples = static_cast<int>(samples.cols());
    summary.fit_kind = options.fit_kind.value_or(fit_kinds().front());
    if (options.data_units.empty()) {
      summary.message = fmt::format(
          "method '{}' works in {}, as the firmware does: give the data's units (--units "
          "nT, uT, mG or G)",
          name(), units);
      return summary;
    }
    try {
      nanotesla_per_unit(options.data_units);
    } catch (const InputError& e) {
      summary.message = e.what();
      return summary;
    }
    const double factor = convert_units(1.0, options.data_units, units);
    SolverOptions converted = options;
    converted.data_units.clear();
    if (options.field_norm) converted.field_norm = convert_units(*options.field_norm, options.data_units, units);
    SolverSummary<Dim> result = run_in_own_units<Dim>(samples_in_units(samples, options.data_units, units), converted);
    if (result.status == SolverStatus::kConverged || result.status == SolverStatus::kNoConvergence) {
      result.calibration = convert_units(result.calibration, units, options.data_units);
      if (result.uncertainty) {
        result.uncertainty->offset /= factor;
        result.uncertainty->residual_sigma /= factor;
      }
    }
    return result;
  }
  return run_in_own_units<Dim>(samples, options);
}

template <int Dim>
SolverSummary<Dim> Solver::run_in_own_units(const Samples<Dim>& samples, const SolverOptions& options) const {
  const auto start = std::chrono::steady_clock::now();
  SolverSummary<Dim> summary;
  const Declarations& declared = declarations_.get(*this);
  const std::vector<FitKind>& kinds = declared.fit_kinds;
  const FitKind kind = options.fit_kind.value_or(kinds.front());
  summary.fit_kind = kind;
  summary.samples = static_cast<int>(samples.cols());
  const auto finish = [&](SolverSummary<Dim>& s) -> SolverSummary<Dim>& {
    s.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return s;
  };

  if (std::find(kinds.begin(), kinds.end(), kind) == kinds.end()) {
    std::vector<std::string> names;
    for (const FitKind k : kinds) names.emplace_back(fit_kind_name(k));
    summary.message =
        fmt::format("method '{}' does not fit '{}'; it fits: {}", name(), fit_kind_name(kind), fmt::join(names, ", "));
    return finish(summary);
  }
  if (options.field_norm && !(std::isfinite(*options.field_norm) && *options.field_norm > 0.0)) {
    summary.message = fmt::format("the reference field must be a positive number, not {}", *options.field_norm);
    return finish(summary);
  }
  if (options.field_norm && !(*options.field_norm >= kSmallestField && *options.field_norm <= kLargestField)) {
    summary.message = fmt::format(
        "the reference field {:g} is outside {:g} .. {:g}, the range the calibration's "
        "arithmetic represents: give it in another unit (and --scale the readings alike)",
        *options.field_norm, kSmallestField, kLargestField);
    return finish(summary);
  }
  OptionValues parsed;
  const OptionValues* values = nullptr;
  EmbeddedSettings embedded;
  // The embedded constraints (solvers/buffer.hpp): the buffer's samples, rounded to float for precision=float.
  Samples<Dim> constrained;
  const Samples<Dim>* fitted = &samples;
  try {
    values = &option_values(options, parsed);
    embedded = embedded_settings(*values, options.method_options);
    if (embedded.buffer_samples > 0) {
      const char* units = working_units();
      constrained = buffered_samples<Dim>(samples, embedded, units != nullptr ? units : options.data_units);
      fitted = &constrained;
    }
  } catch (const InputError& e) {
    summary.message = e.what();
    return finish(summary);
  }
  if (embedded.precision == Precision::kFloat) {
    constexpr double kLargestFloat = 3.4e38;
    if (fitted->allFinite() && !(fitted->cwiseAbs().maxCoeff() < kLargestFloat)) {
      summary.message = fmt::format(
          "readings reach {:.3g}, beyond float's range: precision=float cannot hold them; "
          "rescale them (calibrate --scale)",
          fitted->cwiseAbs().maxCoeff());
      return finish(summary);
    }
    constrained = fitted->template cast<float>().template cast<double>();
    fitted = &constrained;
  }
  Moments<Dim> moments;
  if (std::string problem =
          check_samples<Dim>(*fitted, kind, options.degeneracy_ratio, moments, embedded.precision, options.threads);
      !problem.empty()) {
    summary.message = embedded.buffer_samples > 0 ? fmt::format("the buffer keeps {} of the {} samples: {}",
                                                                fitted->cols(), samples.cols(), problem)
                                                  : std::move(problem);
    return finish(summary);
  }

  SolverSummary<Dim> result = solve_checked<Dim>(SolverInput<Dim>{*fitted, moments, options, *values, kind});
  result.samples = summary.samples;  // the input's count; a buffer's is the diagnostic below
  if (embedded.buffer_samples > 0)
    result.diagnostics.emplace_back("buffer_samples_fitted", static_cast<double>(fitted->cols()));
  finish(result);
  return result;  // moved, not copied (finish returns a reference)
}

template <int Dim>
SolverSummary<Dim> Solver::solve_checked(const SolverInput<Dim>& input) const {
  const SolverOptions& options = input.options;
  SolverSummary<Dim> result;
  if constexpr (Dim == 3) {
    result = solve_spatial(input);
  } else {
    result = solve_planar(input);
  }
  result.fit_kind = input.kind;
  if (result.status != SolverStatus::kConverged && result.status != SolverStatus::kNoConvergence) return result;

  // Scale: corrected magnitude = the reference field, or W of unit determinant (eq. conventions of models/);
  // a firmware emulation's W without a reference field is the firmware's own, whose scale is what the device
  // will output (its radius), not arbitrary.
  Calibration<Dim>& cal = result.calibration;
  const double det = cal.compensation_matrix.determinant();
  if (cal.compensation_matrix.allFinite() && cal.offset.allFinite() && std::isfinite(cal.field_norm) &&
      cal.field_norm > 0.0 && std::isfinite(det) && det != 0.0) {
    const double factor = options.field_norm           ? *options.field_norm / cal.field_norm
                          : working_units() != nullptr ? 1.0
                                                       : std::pow(std::abs(det), -1.0 / Dim);
    cal.compensation_matrix *= factor;
    cal.field_norm *= factor;
    // C = W^{-1} scales by 1 / factor, and with it the scale factors; the residuals are in field units.
    if (result.uncertainty) {
      result.uncertainty->scale_factors /= factor;
      result.uncertainty->residual_sigma *= factor;
    }
  }
  if (!cal.compensation_matrix.allFinite() || !cal.offset.allFinite() || !std::isfinite(cal.field_norm) ||
      !(cal.field_norm > 0.0) || !(std::abs(det) > 0.0)) {
    result.status = SolverStatus::kNumericalFailure;
    result.message = "the solver produced a singular or non-finite calibration";
    result.calibration = Calibration<Dim>{};
  }
  return result;
}

std::string Solver::streaming_refusal(const OptionValues&) const {
  return fmt::format(
      "method '{}' reads the samples themselves, not only their moments, so it cannot update per "
      "sample; track streams als, ellipsoid, merayo and iterative",
      name());
}

SolverSummary<3> Solver::solve_moments(const Moments<3>& moments, long long samples,
                                       const SolverOptions& options) const {
  return in_canonical_form(run_on_moments<3>(moments, samples, options), options.canonical_form);
}

SolverSummary<2> Solver::solve_moments(const Moments<2>& moments, long long samples,
                                       const SolverOptions& options) const {
  return in_canonical_form(run_on_moments<2>(moments, samples, options), options.canonical_form);
}

template <int Dim>
SolverSummary<Dim> Solver::run_on_moments(const Moments<Dim>& moments, long long samples,
                                          const SolverOptions& options) const {
  const auto start = std::chrono::steady_clock::now();
  SolverSummary<Dim> summary;
  const Declarations& declared = declarations_.get(*this);
  const std::vector<FitKind>& kinds = declared.fit_kinds;
  const FitKind kind = options.fit_kind.value_or(kinds.front());
  summary.fit_kind = kind;
  summary.samples = static_cast<int>(std::min<long long>(samples, INT_MAX));
  const auto finish = [&](SolverSummary<Dim>& s) -> SolverSummary<Dim>& {
    s.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return s;
  };
  OptionValues parsed;
  const OptionValues* values = nullptr;
  try {
    values = &option_values(options, parsed);
    const EmbeddedSettings embedded = embedded_settings(*values, options.method_options);
    if (embedded.buffer_samples > 0 || embedded.precision != Precision::kDouble) {
      throw InputError(
          "the embedded options (buffer, precision=float) emulate a firmware's batch; they do not apply "
          "to moments updated per sample");
    }
  } catch (const InputError& e) {
    summary.message = e.what();
    return finish(summary);
  }
  if (std::string refusal = streaming_refusal(*values); !refusal.empty()) {
    summary.message = std::move(refusal);
    return finish(summary);
  }
  if (std::find(kinds.begin(), kinds.end(), kind) == kinds.end()) {
    summary.message = fmt::format("method '{}' does not fit '{}'", name(), fit_kind_name(kind));
    return finish(summary);
  }
  if (options.field_norm && !(std::isfinite(*options.field_norm) && *options.field_norm >= kSmallestField &&
                              *options.field_norm <= kLargestField)) {
    summary.message = fmt::format("the reference field must be a positive number in {:g} .. {:g}, not {}",
                                  kSmallestField, kLargestField, *options.field_norm);
    return finish(summary);
  }
  if (const int needed = fit_unknowns(kind, Dim); samples < needed) {
    summary.message =
        fmt::format("{} samples are too few for a {} fit, which has {} unknowns", samples, fit_kind_name(kind), needed);
    return finish(summary);
  }
  if (std::string problem = check_moments<Dim>(moments, options.degeneracy_ratio); !problem.empty()) {
    summary.message = std::move(problem);
    return finish(summary);
  }
  const Samples<Dim> none(Dim, 0);  // a streaming solver never reads them (streaming_refusal)
  SolverSummary<Dim> result = solve_checked<Dim>(SolverInput<Dim>{none, moments, options, *values, kind});
  result.samples = summary.samples;
  finish(result);
  return result;  // moved, not copied (finish returns a reference)
}

template struct SolverSummary<2>;
template struct SolverSummary<3>;
template std::string check_samples<2>(const Samples<2>&, FitKind, double, Moments<2>&, Precision, int);
template std::string check_samples<3>(const Samples<3>&, FitKind, double, Moments<3>&, Precision, int);
template std::string check_moments<2>(const Moments<2>&, double);
template std::string check_moments<3>(const Moments<3>&, double);

}  // namespace magbench
