// magbench track: online calibration of a recording read as a stream (solvers/streaming.hpp, docs/online.md).
// The moments are updated per sample, solved every --every samples and at the last one, one CSV row each;
// iterative's window=stream iterates once per completed window instead (solvers/iterative.hpp).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <optional>
#include <stdexcept>
#include <type_traits>

#include "cli/commands.hpp"
#include "magbench/io/atomic_file.hpp"
#include "magbench/solvers/iterative.hpp"
#include "magbench/solvers/registry.hpp"
#include "magbench/solvers/streaming.hpp"

namespace magbench::cli {
namespace {

template <int Dim>
std::string csv_header() {
  std::string header = "sample,converged";
  for (int j = 1; j <= Dim; ++j) header += fmt::format(",o{}", j);
  for (int i = 1; i <= Dim; ++i) {
    for (int j = 1; j <= Dim; ++j) header += fmt::format(",w{}{}", i, j);
  }
  return header + ",field\n";
}

// One row: the numbers at full precision (a row read back is the calibration), empty when there is none.
// W in calibrate's default canonical form, the symmetric one (models/calibration.hpp).
template <int Dim>
std::string csv_row(long long sample, bool converged, std::optional<Calibration<Dim>> calibration) {
  std::string row = fmt::format("{},{}", sample, converged ? 1 : 0);
  if (calibration) {
    try {
      calibration = to_canonical(*calibration, CanonicalForm::kSymmetric);
    } catch (const std::invalid_argument&) {
      calibration.reset();  // not positive definite: no calibration to write
    }
  }
  if (!calibration) return row + std::string(Dim + Dim * Dim + 1, ',') + "\n";
  for (int j = 0; j < Dim; ++j) row += fmt::format(",{:.17g}", calibration->offset(j));
  for (int i = 0; i < Dim; ++i) {
    for (int j = 0; j < Dim; ++j) row += fmt::format(",{:.17g}", calibration->compensation_matrix(i, j));
  }
  return row + fmt::format(",{:.17g}\n", calibration->field_norm);
}

// Calibrator: StreamingCalibrator (moments) or IterativeWindowStream (the paper's windows).
template <int Dim, class Calibrator>
int track_with(Calibrator& calibrator, const Samples<Dim>& samples, const TrackArgs& args) {
  std::optional<OffsetRampFilter<Dim>> filter;
  if constexpr (std::is_same_v<Calibrator, StreamingCalibrator<Dim>>) {
    if (args.drift == "ramp") filter.emplace(*args.half_life);
  }
  std::string text = csv_header<Dim>();
  bool last_usable = false, last_has_calibration = false;
  std::string last_message;
  const Eigen::Index n = samples.cols();
  for (Eigen::Index i = 0; i < n; ++i) {
    const Vector<Dim> y = samples.col(i);
    if (filter) filter->update(y);  // the previous shape's filter first: the row below then holds sample i
    calibrator.update(y);
    if ((i + 1) % args.every != 0 && i + 1 != n) continue;
    const SolverSummary<Dim> summary = calibrator.current();
    const bool usable = summary.status == SolverStatus::kConverged || summary.status == SolverStatus::kNoConvergence;
    std::optional<Calibration<Dim>> calibration;
    if (usable) calibration = summary.calibration;
    if constexpr (std::is_same_v<Calibrator, StreamingCalibrator<Dim>>) {
      if (filter && summary.converged()) filter->set_shape(summary.calibration, calibrator.moments().samples());
    }
    if (filter) calibration = filter->started() ? std::optional<Calibration<Dim>>(filter->calibration()) : std::nullopt;
    last_usable = calibration.has_value() && summary.converged();
    last_has_calibration = calibration.has_value();
    last_message = summary.converged() ? "" : summary.BriefReport();
    text += csv_row<Dim>(static_cast<long long>(i + 1), summary.converged() && calibration.has_value(), calibration);
  }
  emit(args.output_path, text);
  if (!last_usable) {
    std::cerr << fmt::format("magbench track: the last row (sample {}) {}: {}\n", n,
                             last_has_calibration ? "has not converged" : "has no calibration",
                             last_message.empty() ? "the ramp filter has not started" : last_message);
  }
  return last_usable ? 0 : kExitSolverFailed;
}

}  // namespace

int run_track(const TrackArgs& args) {
  const Solver& solver = find_solver(args.method);
  const int dim = args.planar ? 2 : 3;
  if (args.planar && !solver.supports_planar()) {
    throw InputError(fmt::format("method '{}' has no planar (2-D) version", solver.name()));
  }
  if (!args.planar && !solver.supports_spatial()) {
    throw InputError(fmt::format("method '{}' is planar only: add --planar", solver.name()));
  }
  if (args.half_life && !(std::isfinite(*args.half_life) && *args.half_life >= 1.0)) {
    throw InputError(fmt::format("--half-life {}: expected a number of samples, at least 1", *args.half_life));
  }
  if (args.drift != "none" && args.drift != "ramp") {
    throw InputError(fmt::format("--drift '{}': expected none or ramp", args.drift));
  }
  if (args.drift == "ramp" && !args.half_life) {
    throw InputError("--drift ramp needs --half-life: the filter's memory and the shape's forgetting, in samples");
  }
  if (args.field && !(std::isfinite(*args.field) && *args.field >= kSmallestField && *args.field <= kLargestField)) {
    throw InputError(fmt::format("--field {}: expected a positive field in {:g} .. {:g}", *args.field, kSmallestField,
                                 kLargestField));
  }
  SolverOptions options;
  options.field_norm = args.field;
  if (args.fit) options.fit_kind = parse_fit_kind(*args.fit);
  options.method_options = args.options;
  // W as solved: the ramp filter's offset is computed with it, as it always was (same bytes), and the
  // iterative windows give theirs; csv_row writes the symmetric form.
  options.canonical_form.reset();
  // iterative's window=stream runs on the stream's own windows, which forget all but the newest q samples.
  const bool windows = solver.name() == "iterative" && IterativeWindowStream<3>::applies(options);
  if (windows && args.half_life) {
    throw InputError(
        "--half-life does not apply to iterative window=stream: each iteration fits only the newest "
        "window of window_size samples, which already forgets every older one");
  }
  if (std::string reason = windows ? std::string() : StreamingCalibrator<3>::refusal(solver, options);
      !reason.empty()) {
    throw InputError(fmt::format("method '{}' cannot track: {}", solver.name(), reason));
  }
  const std::vector<FitKind> kinds = solver.fit_kinds();
  if (std::find(kinds.begin(), kinds.end(), options.fit_kind.value_or(kinds.front())) == kinds.end()) {
    throw InputError(fmt::format("method '{}' does not fit '{}'", solver.name(), *args.fit));
  }
  check_output_paths({args.output_path}, {args.recording.input_path});

  const SampleTable table = read_recording(args.recording, dim);
  for (Eigen::Index i = 0; i < table.values.cols(); ++i) {
    if (!table.values.col(i).allFinite()) {
      throw InputError(fmt::format("{}: sample {} is not finite: remove it or fix the recording",
                                   args.recording.input_path == "-" ? kStandardInputName : args.recording.input_path,
                                   i + 1));
    }
  }
  if (table.values.cols() == 0) {
    throw InputError(fmt::format("{}: no samples",
                                 args.recording.input_path == "-" ? kStandardInputName : args.recording.input_path));
  }
  if (windows) {
    // Constructed before any output: a bad option is refused (exit 2) with nothing written.
    if (dim == 2) {
      IterativeWindowStream<2> calibrator(options);
      return track_with<2>(calibrator, Samples<2>(table.values), args);
    }
    IterativeWindowStream<3> calibrator(options);
    return track_with<3>(calibrator, Samples<3>(table.values), args);
  }
  if (dim == 2) {
    StreamingCalibrator<2> calibrator(solver, options, args.half_life.value_or(0.0));
    return track_with<2>(calibrator, Samples<2>(table.values), args);
  }
  StreamingCalibrator<3> calibrator(solver, options, args.half_life.value_or(0.0));
  return track_with<3>(calibrator, Samples<3>(table.values), args);
}

}  // namespace magbench::cli
