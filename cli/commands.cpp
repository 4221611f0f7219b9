#include "cli/commands.hpp"
#include "cli/plot.hpp"
#include "cli/imu_columns.hpp"
#include "magbench/alignment/estimator.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <malloc.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iterator>
#include <optional>
#include <string_view>
#include <thread>
#include <sstream>
#include <iostream>

#include "magbench/compare/check.hpp"
#include "magbench/compare/experiment.hpp"
#include "magbench/compare/recordings.hpp"
#include "cli/recordings_command.hpp"
#include "magbench/compare/online.hpp"
#include "magbench/firmware/exports.hpp"
#include "magbench/firmware/gates.hpp"
#include "magbench/firmware/orientation.hpp"
#include "magbench/io/atomic_file.hpp"
#include "magbench/io/csv.hpp"
#include "magbench/io/json_io.hpp"
#include "magbench/models/body_frame.hpp"
#include "magbench/models/cramer_rao.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/quality/inspect.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/buffer.hpp"
#include "magbench/solvers/external.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench::cli {

void emit(const std::string& path, const std::string& text) {
  OutputSet outputs;
  outputs.add(path, text);
  outputs.commit();
}

int run_simulate(const SimulateArgs& args) {
  check_output_paths({args.truth_path, args.output_path}, {args.scenario_path});
  const JsonDocument file = read_json_document(args.scenario_path);
  nlohmann::json document = file.value;
  for (const auto& assignment : args.overrides) apply_override(document, assignment);
  if (args.seed) apply_override(document, fmt::format("seed={}", *args.seed));
  if (args.samples) apply_override(document, fmt::format("sampling.samples={}", *args.samples));
  // Errors name the file's line and column only when the document is the file as written.
  const bool as_written = args.overrides.empty() && !args.seed && !args.samples;
  const Scenario scenario = as_written ? scenario_from_json(file) : scenario_from_json(document, args.scenario_path);
  const Recording recording = simulate(scenario);
  if (!recording.raw.allFinite()) {
    throw InputError(fmt::format("{}: the scenario's values give non-finite readings", args.scenario_path));
  }

  std::string csv;
  if (scenario.imu.enabled) {
    Eigen::MatrixXd rows(10, recording.raw.cols());
    rows.row(0) = Eigen::Map<const Eigen::RowVectorXd>(recording.time_s.data(), recording.raw.cols());
    rows.middleRows(1, 3) = recording.raw;
    rows.middleRows(4, 3) = recording.accel;
    rows.middleRows(7, 3) = recording.gyro;
    csv = format_csv({"t", "mx", "my", "mz", "ax", "ay", "az", "gx", "gy", "gz"}, rows);
  } else if (recording.time_s.empty()) {
    csv = format_csv({"x", "y", "z"}, recording.raw);
  } else {
    Eigen::MatrixXd rows(4, recording.raw.cols());
    rows.row(0) = Eigen::Map<const Eigen::RowVectorXd>(recording.time_s.data(), recording.raw.cols());
    rows.bottomRows(3) = recording.raw;
    csv = format_csv({"t", "x", "y", "z"}, rows);
  }
  // One set, the truth renamed first: a raw file on disk always has its truth beside it.
  OutputSet outputs;
  if (!args.truth_path.empty()) outputs.add(args.truth_path, truth_to_json(scenario, recording).dump(2) + "\n");
  outputs.add(args.output_path, std::move(csv));
  outputs.commit();
  return 0;
}

SampleTable read_recording(const RecordingArgs& args, int dim, bool keep_other_fields) {
  ReadOptions options;
  options.scale = args.scale;
  options.collapse_repeats = !args.keep_repeats && !keep_other_fields;
  options.keep_other_fields = keep_other_fields;
  if (args.columns.empty()) {
    const std::vector<std::string> plain = {"x", "y", "z"}, prefixed = {"mx", "my", "mz"};
    options.columns.assign(plain.begin(), plain.begin() + dim);
    options.alternative_columns.assign(prefixed.begin(), prefixed.begin() + dim);
  } else if (static_cast<int>(args.columns.size()) != dim) {
    throw InputError(fmt::format("--columns names {} columns; {} needs {}", args.columns.size(),
                                 dim == 2 ? "--planar" : "a 3-D calibration", dim));
  } else {
    options.columns = args.columns;
  }
  SampleTable table = read_samples(args.input_path, options);
  // The reader's block list is freed by now (24 B per 3-D sample, docs/cli.md's reader figures): hand its
  // pages back at once, rather than leave them resident under the allocator's later, smaller allocations,
  // so that a solve's own memory does not stack on top of the reading's.
  ::malloc_trim(0);
  return table;
}

std::optional<Finding> planarity_finding(const RecordingArgs& args) {
  if (!args.columns.empty() || args.input_path == "-") return std::nullopt;
  try {
    return not_planar_finding(read_recording(args, 3).values);
  } catch (const InputError&) {
    return std::nullopt;  // no z column: nothing to judge by
  }
}

namespace {

// A recording's or calibration's path as messages name it ("-" is standard input).
std::string display_name(const std::string& path) { return path == "-" ? kStandardInputName : path; }

nlohmann::json input_to_json(const SampleTable& table, const RecordingArgs& args) {
  return {{"columns", table.columns},
          {"rows", table.data_rows},
          {"repeated_rows", table.repeated_rows},
          {"repeats", args.keep_repeats ? "kept" : "collapsed"},
          {"scale", args.scale},
          {"separator", table.whitespace_separated ? "whitespace" : "comma"}};
}

std::string gates_table(const GateReport& report) {
  std::string text = fmt::format("{:<10} {:<13} {:>12}  {:<34} {}\n", "firmware", "check", "value", "limit", "verdict");
  for (const auto& c : report.checks) {
    text += fmt::format("{:<10} {:<13} {:>12}  {:<34} {}{}\n", c.firmware, c.check,
                        c.verdict == GateVerdict::kUnknown ? std::string("-") : fmt::format("{:.4g}", c.value), c.limit,
                        gate_verdict_name(c.verdict), c.note.empty() ? "" : fmt::format(" ({})", c.note));
  }
  for (const std::string& firmware : report.firmwares()) {
    text += fmt::format("{}: {}\n", firmware, gate_verdict_name(report.verdict(firmware)));
  }
  return text;
}

nlohmann::json gates_to_json(const GateReport& report) {
  nlohmann::json out = nlohmann::json::object();
  for (const std::string& firmware : report.firmwares()) {
    nlohmann::json checks = nlohmann::json::array();
    for (const auto& c : report.checks) {
      if (c.firmware != firmware) continue;
      nlohmann::json check = {{"check", c.check}, {"limit", c.limit}, {"verdict", gate_verdict_name(c.verdict)}};
      check["value"] = c.verdict == GateVerdict::kUnknown ? nlohmann::json(nullptr) : nlohmann::json(c.value);
      checks.push_back(check);
    }
    out[firmware] = {{"verdict", gate_verdict_name(report.verdict(firmware))}, {"checks", checks}};
  }
  return out;
}

// The human summary of a calibration on stderr (stdout keeps only the JSON or export): what was fitted, how
// well, and one line of advice when the fit leaves more spread than a still sensor's noise explains.
template <int Dim>
void print_calibrate_summary(const SolverSummary<Dim>& summary, const Solver& solver, double residual_rms,
                             const CalibrateArgs& args, const ReferenceField& reference) {
  const double spread = residual_rms / summary.calibration.field_norm;
  std::string text = fmt::format(
      "magbench calibrate: {} ({} fit{}), {} samples, field {:.4g} ({}), residual spread {:.3g} % of the field (RMS), "
      "converged after {} iteration{}\n",
      solver.name(), fit_kind_name(summary.fit_kind), Dim == 2 ? ", planar" : "", summary.samples,
      summary.calibration.field_norm,
      reference.site ? "from " + reference.source()
      : args.field   ? std::string("given with --field")
                     : std::string("fitted"),
      100.0 * spread, summary.iterations, summary.iterations == 1 ? "" : "s");
  if (spread > kNoisyRecordingShare) {
    const std::string inspect =
        fmt::format("magbench inspect {}{}", Dim == 2 ? "--planar " : "", args.recording.input_path);
    text += summary.fit_kind == FitKind::kFull
                ? fmt::format(
                      "magbench calibrate: advice: {:.3g} % is more than a sensor held still shows (up to {:.0f} "
                      "%): look for outliers, poor coverage or nearby iron with `{}`\n",
                      100.0 * spread, 100.0 * kNoisyRecordingShare, inspect)
                : fmt::format(
                      "magbench calibrate: advice: the {} fit leaves {:.3g} % (more than {:.0f} %): fit the soft "
                      "iron too (--method als, or `magbench recommend`), and check the recording with `{}`\n",
                      fit_kind_name(summary.fit_kind), 100.0 * spread, 100.0 * kNoisyRecordingShare, inspect);
  }
  std::cerr << text;
}

// The sample period for --gyro-constraint: the constraint takes one step between consecutive samples, so the
// time column must be uniform (every step within 5 % of the median step).
double uniform_period_s(const ImuData& imu, const std::string& path) {
  if (!imu.time_s || imu.time_s->size() < 2) {
    throw InputError(fmt::format("{}: --gyro-constraint needs a time column (--time) with at least 2 rows", path));
  }
  const std::vector<double>& t = *imu.time_s;
  std::vector<double> steps;
  for (std::size_t k = 1; k < t.size(); ++k) steps.push_back(t[k] - t[k - 1]);
  const double median_step = median_high(steps);
  for (std::size_t k = 0; k < steps.size(); ++k) {
    if (std::abs(steps[k] - median_step) > 0.05 * median_step) {
      throw InputError(
          fmt::format("{}: --gyro-constraint needs a uniform sample rate: the step from row {} to {} is {:g} "
                      "s, the median step {:g} s",
                      path, k + 1, k + 2, steps[k], median_step));
    }
  }
  return median_step;
}

template <int Dim>
int calibrate_with(const Solver& solver, const SampleTable& table, const SolverOptions& options,
                   const CalibrateArgs& args, const ReferenceField& reference, const ImuData* imu = nullptr) {
  const std::string path = display_name(args.recording.input_path);
  const Samples<Dim> samples = table.values;
  // W in --canonical's form from the solver; an alignment (--accel) starts from the symmetric one, whatever
  // --canonical says (docs/alignment.md: R rotates the sensor-frame calibration's axes).
  SolverOptions solve_options = options;
  if (imu) solve_options.canonical_form = CanonicalForm::kSymmetric;
  // The moment pass's threads: the same bits with any number (SolverOptions::threads), so the default may follow
  // the machine.
  const int cores = std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, kMaxThreads);
  solve_options.threads = args.threads.value_or(samples.cols() >= kThreadedSamples ? cores : 1);
  const SolverSummary<Dim> summary = solver.solve(samples, solve_options);
  if (summary.status == SolverStatus::kInvalidInput) {
    std::cerr << fmt::format("magbench calibrate: {}: {}\n", path, summary.message);
    return kExitBadInput;
  }
  if (!summary.converged()) {
    std::cerr << fmt::format("magbench calibrate: {}: method '{}' failed: {}\n", path, solver.name(),
                             summary.BriefReport());
    return kExitSolverFailed;
  }
  if (const std::string problem = calibration_problem(summary.calibration); !problem.empty()) {
    std::cerr << fmt::format("magbench calibrate: {}: method '{}' gave a calibration that cannot be used: {}\n", path,
                             solver.name(), problem);
    return kExitSolverFailed;
  }
  const double residual_rms = summary.calibration.residual_rms(samples);  // the one pass over the samples for it
  nlohmann::json out = summary_to_json<Dim>(summary, residual_rms, solver.name());
  out["input"] = input_to_json(table, args.recording);
  if (!args.units.empty()) out["units"] = args.units;  // of offset, field and residual_rms; apply converts with it
  // The model's field at --site (the inclination for an alignment's start); "field" is its magnitude in --units.
  if (reference.site) {
    out["site_field"] = site_field_to_json(*reference.site);
    out["site_field"]["units"] = reference.units;
    out["site_field"]["field_in_units"] = *reference.magnitude;
  }
  if (!args.quiet) print_calibrate_summary<Dim>(summary, solver, residual_rms, args, reference);
  if (args.timing) {
    out["wall_time_s"] = summary.wall_time_s;
    // An external program's is its process's wall time, start-up included (docs/external.md).
    out["timing"] = runs_external_process(solver) ? "external_process" : "in_process";
  }
  Calibration<Dim> shipped = summary.calibration;
  std::string frame;                  // the axes of the corrected vectors, for the exports' headers
  std::optional<PolarFactors> mount;  // an aligned calibration's W_b = rotation * symmetric
  if constexpr (Dim == 3) {
    if (imu) {
      // The magnitude-only fit aligned to the accelerometer (docs/alignment.md): W in its frame, no rotation
      // left free, so no canonical form applies.
      AlignmentOptions alignment_options;
      if (args.gyro_constraint) alignment_options.gyro_constraint_period_s = uniform_period_s(*imu, path);
      const AlignmentSummary aligned = align_to_accelerometer(summary.calibration, samples, imu->accel,
                                                              imu->gyro ? &*imu->gyro : nullptr, alignment_options);
      if (!aligned.ok) {
        std::cerr << fmt::format("magbench calibrate: {}: {}\n", path, aligned.BriefReport());
        return aligned.degenerate ? kExitBadInput : kExitSolverFailed;
      }
      shipped = aligned.calibration;
      out["offset"] = {shipped.offset(0), shipped.offset(1), shipped.offset(2)};
      nlohmann::json rows = nlohmann::json::array();
      for (int r = 0; r < 3; ++r)
        rows.push_back(
            {shipped.compensation_matrix(r, 0), shipped.compensation_matrix(r, 1), shipped.compensation_matrix(r, 2)});
      out["matrix"] = rows;
      out["canonical"] = "aligned";
      out["residual_rms"] = shipped.residual_rms(samples);
      add_alignment_json(out, aligned, *imu, alignment_options);
      if (args.gyro_constraint) {
        out["alignment"]["gyro_constraint"] = {
            {"pairs", aligned.gyro_pairs},
            {"period_s", alignment_options.gyro_constraint_period_s},
            {"gyro_bias_rad_s", {aligned.gyro_bias(0), aligned.gyro_bias(1), aligned.gyro_bias(2)}},
            {"sigma", aligned.gyro_sigma}};
      }
      // Mount orientation (docs/orientation.md): the rotation factor of W_b = R S (S symmetric: the sensor-frame
      // fit with no rotation in it), its nearest ArduPilot COMPASS_ORIENT / PX4 CAL_MAG0_ROT and the residual.
      mount = polar_decomposition(shipped.compensation_matrix);
      out["mount_orientation"] = mount_orientation_json(mount->rotation);
      nlohmann::json mount_rows = nlohmann::json::array();
      for (int r = 0; r < 3; ++r)
        mount_rows.push_back({mount->rotation(r, 0), mount->rotation(r, 1), mount->rotation(r, 2)});
      out["mount_orientation"]["sensor_to_body"] = mount_rows;
      // A mount the requested firmware format cannot write: refused here, before any warning (one message).
      if (const std::optional<std::string> why =
              unrepresentable_mount(parse_export_format(args.emit), mount->rotation)) {
        std::cerr << "magbench calibrate: " << *why << "\n";
        return kExitGateFailed;
      }
      for (const Firmware firmware : {Firmware::kArduPilot, Firmware::kPx4}) {
        const MountOrientation o = nearest_standard_rotation(mount->rotation, firmware);
        if (!o.warning()) continue;
        std::cerr << fmt::format("magbench calibrate: warning: {}{}\n", mount_orientation_warning(o),
                                 firmware == Firmware::kArduPilot
                                     ? " (--emit ardupilot writes it exactly as the custom rotation COMPASS_ORIENT 101)"
                                     : " (--emit px4 is refused: PX4's standard rotations cannot describe it)");
      }
      frame = "the accelerometer's axes (aligned by magbench calibrate --accel)";
      if (!args.quiet) std::cerr << "magbench calibrate: " << aligned.BriefReport() << "\n";
    }
  }
  OutputSet outputs;
  if constexpr (Dim == 3) {
    if (args.gates) {
      const std::optional<double> gauss = args.units.empty() ? std::nullopt : std::optional(gauss_per_unit(args.units));
      const GateReport report = evaluate_gates(summary.calibration, samples, gauss);
      out["gates"] = gates_to_json(report);
      std::cerr << gates_table(report);
    }
  }
  const ExportFormat format = parse_export_format(args.emit);
  if (format != ExportFormat::kJson) {
    const std::string provenance = fmt::format("method {}, {} samples of {}", solver.name(), summary.samples,
                                               std::filesystem::path(path).filename().string());
    if constexpr (Dim == 3) {
      if (mount && (format == ExportFormat::kArduPilot || format == ExportFormat::kPx4)) {
        // The orientation parameter beside the symmetric factor (firmware/exports.hpp, ExportAlignment); a mount
        // it cannot write was refused above.
        Calibration<3> sensor_frame = shipped;
        sensor_frame.compensation_matrix = mount->symmetric;
        outputs.add(args.output_path, export_calibration(sensor_frame, format, provenance, args.units,
                                                         args.recording.scale, ExportAlignment{mount->rotation}));
      } else {
        outputs.add(args.output_path,
                    export_calibration(shipped, format, provenance, args.units, args.recording.scale, frame));
      }
    } else {
      outputs.add(args.output_path, export_calibration(shipped, format, provenance, args.units, args.recording.scale));
    }
  } else {
    outputs.add(args.output_path, out.dump(2) + "\n");
  }
  if (!args.plot_prefix.empty()) {
    const std::string script = find_plot_script();
    add_plot(outputs, args.plot_prefix, table.values, shipped.apply(samples));
    outputs.prepare();
    const std::string title = fmt::format("magbench calibrate --method {}: {} ({} samples)", solver.name(),
                                          std::filesystem::path(path).filename().string(), summary.samples);
    draw_plot(outputs, script, "calibrate", args.plot_prefix, {fmt::format("{}", shipped.field_norm), title});
  }
  outputs.commit();
  return 0;
}

}  // namespace

int run_calibrate(const CalibrateArgs& args) {
  const Solver& solver = find_solver(args.method);
  const int dim = args.planar ? 2 : 3;
  // Refused before any work: what cannot be written.
  const ExportFormat format = parse_export_format(args.emit);
  if (!args.units.empty()) nanotesla_per_unit(args.units);
  if (args.planar && args.gates) {
    throw InputError(
        "--gates judges a 3-D calibration: ArduPilot's, PX4's and MotionCal's acceptance checks have no 2-D "
        "form (drop --gates, or calibrate in 3-D)");
  }
  if (args.planar && format != ExportFormat::kJson && format != ExportFormat::kC && format != ExportFormat::kMatlab) {
    throw InputError(
        fmt::format("--emit {} with --planar: the format has no 2-D form (its calibrations are 3-D); a planar "
                    "calibration exports as json, c or matlab",
                    args.emit));
  }
  if (*firmware_units(format) != '\0' && args.units.empty()) {
    throw InputError(
        fmt::format("--emit {} writes the offset in {}: give the units of the data with --units nT|uT|mG|G", args.emit,
                    firmware_units(format)));
  }
  if (args.planar && !solver.supports_planar()) {
    throw InputError(fmt::format("method '{}' has no planar (2-D) version", solver.name()));
  }
  if (!args.planar && !solver.supports_spatial()) {
    throw InputError(fmt::format("method '{}' is planar only: add --planar", solver.name()));
  }

  const ReferenceField reference = reference_field(args.field, args.site, args.units, args.planar);
  SolverOptions options;
  options.field_norm = reference.magnitude;
  if (args.fit) options.fit_kind = parse_fit_kind(*args.fit);
  options.method_options = args.options;
  options.data_units = args.units;
  options.canonical_form = args.canonical == "upper" ? CanonicalForm::kUpperTriangular : CanonicalForm::kSymmetric;
  // Refuse bad options (the embedded ones' combinations too) before reading.
  embedded_settings(OptionValues::parse(solver.accepted_option_specs(), args.options, solver.name()), args.options);
  std::vector<std::string> outputs =
      args.plot_prefix.empty() ? std::vector<std::string>{} : plot_outputs(args.plot_prefix);
  outputs.push_back(args.output_path);
  check_output_paths(outputs, {args.recording.input_path});
  if (!args.plot_prefix.empty()) find_plot_script();

  if (args.gyro_constraint && (args.gyro_columns.empty() || args.time_column.empty() || args.no_accel)) {
    throw InputError(
        "--gyro-constraint is a constraint of the alignment: give --gyro and --time (and accelerometer "
        "columns, not --no-accel)");
  }
  std::optional<ImuData> imu;
  SampleTable table = read_calibration_recording(args, imu);
  if (args.gyro_constraint && !imu) {
    throw InputError("--gyro-constraint: the recording has no accelerometer columns (--accel) to align to");
  }
  if (imu && format == ExportFormat::kMotionCal) {
    // MotionCal stores a symmetric matrix and has no orientation parameter (ardupilot and px4 write theirs, with
    // the symmetric factor: calibrate_with). Columns found in the header give the sensor-frame calibration it
    // always had; --accel given is refused.
    if (!imu->accel_detected) {
      throw InputError(
          fmt::format("--emit {} with --accel: MotionCal stores a symmetric matrix and has no orientation "
                      "parameter for the alignment: use --emit ardupilot, px4, json, c, matlab or magneto",
                      args.emit));
    }
    if (!args.quiet) {
      std::cerr << fmt::format(
          "magbench calibrate: note: accelerometer columns {} found, not used: --emit {} stores a "
          "symmetric matrix in the sensor frame (give --no-accel to silence this)\n",
          fmt::join(imu->accel_columns, ","), args.emit);
    }
    imu.reset();
    table = read_recording(args.recording, 3);  // the magnetometer's columns alone, repeats judged on them as before
  }
  if (dim == 2) {
    if (const std::optional<Finding> finding = planarity_finding(args.recording)) {
      std::cerr << fmt::format("magbench calibrate: warning: {}: {}; {}\n", args.recording.input_path, finding->problem,
                               finding->advice);
    }
    return calibrate_with<2>(solver, table, options, args, reference);
  }
  return calibrate_with<3>(solver, table, options, args, reference, imu ? &*imu : nullptr);
}

namespace {

std::string read_standard_input() {
  std::string text((std::istreambuf_iterator<char>(std::cin)), std::istreambuf_iterator<char>());
  if (std::cin.bad()) throw InputError(fmt::format("{}: read error", kStandardInputName));
  return text;
}

// The corrected columns where the raw ones were, every other field as it was, every row. The corrected
// columns are named x, y[, z] (as before), or keep their own names when another column has one of those.
template <int Dim>
std::string corrected_table(const SampleTable& table, const Samples<Dim>& corrected, const std::string& source) {
  const std::size_t fields = table.requested_fields.size() + table.other_field_count;
  std::vector<std::string> names(fields);
  for (std::size_t f = 0; f < fields; ++f) {
    names[f] = f < table.header_fields.size() ? table.header_fields[f] : std::to_string(f + 1);
  }
  const std::vector<std::string> plain = {"x", "y", "z"};
  bool clash = false;
  for (std::size_t f = 0; f < fields; ++f) {
    const bool requested =
        std::find(table.requested_fields.begin(), table.requested_fields.end(), f) != table.requested_fields.end();
    clash = clash || (!requested && std::find(plain.begin(), plain.begin() + Dim, names[f]) != plain.begin() + Dim);
  }
  std::vector<int> axis_of(fields, -1);
  for (int c = 0; c < Dim; ++c) {
    const std::size_t f = table.requested_fields[static_cast<std::size_t>(c)];
    axis_of[f] = c;
    names[f] = clash ? table.columns[static_cast<std::size_t>(c)] : plain[static_cast<std::size_t>(c)];
  }
  std::string out = fmt::format("{}\n", fmt::join(names, ","));
  std::size_t other = 0;  // read position in table.other_fields
  for (Eigen::Index i = 0; i < corrected.cols(); ++i) {
    for (std::size_t f = 0; f < fields; ++f) {
      if (f > 0) out.push_back(',');
      if (axis_of[f] >= 0) {
        fmt::format_to(std::back_inserter(out), "{}", corrected(axis_of[f], i));
      } else {
        const std::size_t end = table.other_fields.find('\n', other);
        const std::string_view field = std::string_view(table.other_fields).substr(other, end - other);
        if (field.find(',') != std::string_view::npos) {  // whitespace-separated input: it would split the CSV row
          throw InputError(fmt::format("{}: data row {}, column {} holds '{}': a comma cannot pass into the CSV output",
                                       source, i + 1, names[f], field));
        }
        out.append(field);
        other = end + 1;
      }
    }
    out.push_back('\n');
  }
  return out;
}

}  // namespace

int run_apply(const ApplyArgs& args) {
  check_output_paths({args.output_path}, {args.calibration_path, args.recording.input_path});
  const bool calibration_from_stdin = args.calibration_path == "-";
  if (calibration_from_stdin && args.recording.input_path == "-") {
    throw InputError("apply - -: the calibration and the recording cannot both come from standard input");
  }
  const std::string source = display_name(args.calibration_path);
  const std::string text = calibration_from_stdin ? read_standard_input() : read_text_file(args.calibration_path);
  const ExportFormat format = detect_export_format(text, source);
  ImportedCalibration imported = import_calibration(text, format, source);

  // Units: the calibration's numbers into the recording's (--units, else those recorded with the calibration).
  if (!args.units.empty()) nanotesla_per_unit(args.units);
  const std::string units = args.units.empty() ? imported.data_units : args.units;
  std::string units_note;
  if (!imported.units.empty()) {
    if (units.empty()) {
      throw InputError(
          fmt::format("{}: the calibration's offset is in {} and the units of the recording are not recorded "
                      "with it: give them with --units nT|uT|mG|G",
                      source, imported.units));
    }
    std::visit([&](auto& cal) { cal = convert_units(cal, imported.units, units); }, imported.calibration);
    units_note = imported.units == units
                     ? fmt::format("units {}", units)
                     : fmt::format("units {} (converted from the calibration's {})", units, imported.units);
  } else {
    units_note = units.empty() ? "units not recorded (the calibration's taken as the recording's)"
                               : fmt::format("units {} (the calibration records none: taken as the same)", units);
  }
  // The scale the calibration was made with applies to the raw readings again.
  RecordingArgs recording = args.recording;
  std::string scale_note;
  if (imported.input_scale) {
    if (args.scale_given && recording.scale != *imported.input_scale) {
      throw InputError(
          fmt::format("--scale {}: {} was made from readings times {} (its recorded input scale): give "
                      "that --scale or none",
                      recording.scale, source, *imported.input_scale));
    }
    recording.scale = *imported.input_scale;
    scale_note = fmt::format("input scale {} ({})", recording.scale,
                             args.scale_given ? "given by --scale, as recorded" : "recorded in the calibration");
  } else {
    scale_note = fmt::format("input scale {} ({}; the calibration records none)", recording.scale,
                             args.scale_given ? "given by --scale" : "the default");
  }
  // A calibration aligned by calibrate --accel gives body-frame vectors: said in the header.
  std::string frame_note;
  if (format == ExportFormat::kJson) {
    const nlohmann::json document = parse_json_text(text, source);
    if (document.is_object() && document.value("frame", "") == "accelerometer")
      frame_note = "; frame: the accelerometer's axes";
  } else if (text.find("Frame: the accelerometer's axes") != std::string::npos ||
             text.find("(aligned with the accelerometer)") != std::string::npos) {
    frame_note = "; frame: the accelerometer's axes";
  }
  std::visit(
      [&](const auto& cal) {
        if (const std::string problem = calibration_problem(cal); !problem.empty()) {
          throw InputError(fmt::format("{}: {}", source, problem));
        }
        constexpr int dim = std::decay_t<decltype(cal)>::kDim;
        const SampleTable table = read_recording(recording, dim, true);
        const Samples<dim> raw = table.values;
        emit(args.output_path,
             fmt::format("# magbench apply: {} ({}); {}; {}{}\n", source, export_format_name(format), units_note,
                         scale_note, frame_note) +
                 corrected_table<dim>(table, cal.apply(raw), display_name(args.recording.input_path)));
      },
      imported.calibration);
  return 0;
}

namespace {

// The bound for the truth's own sample directions, regenerated from the scenario the truth file records.
CramerRaoBound bound_for(const nlohmann::json& truth_document, const std::string& truth_path, double sigma) {
  if (!truth_document.contains("scenario")) {
    throw InputError(
        fmt::format("{}: --noise needs the truth file written by `magbench simulate --truth` (its "
                    "\"scenario\" gives the sample directions the bound depends on)",
                    truth_path));
  }
  const Recording recording = simulate(scenario_from_json(truth_document["scenario"], truth_path + ": scenario"));
  const Samples<3> noise_free = recording.truth.noise_free_readings(recording.body_field);
  const CramerRaoBound bound = cramer_rao_bound(recording.truth.calibration(), noise_free, sigma);
  if (!bound.valid) {
    throw InputError(
        fmt::format("{}: the samples do not determine every parameter (planar or degenerate "
                    "directions): the bound is infinite",
                    truth_path));
  }
  return bound;
}

}  // namespace

int run_evaluate(const EvaluateArgs& args) {
  check_output_paths({args.output_path}, {args.calibration_path, args.truth_path});
  const AnyCalibration calibration =
      calibration_from_json(read_json_file(args.calibration_path), args.calibration_path);
  const nlohmann::json truth_document = read_json_file(args.truth_path);
  const Truth truth = truth_from_json(truth_document, args.truth_path);
  check_calibration_fits_truth(calibration, args.calibration_path, truth_document, args.truth_path);
  if (args.noise_sigma && std::holds_alternative<Calibration<2>>(calibration)) {
    throw InputError(fmt::format("{}: --noise: the Cramer-Rao bound is implemented for 3-D calibrations only",
                                 args.calibration_path));
  }
  const ErrorMetrics metrics = std::visit(
      [&](const auto& cal) {
        try {
          return evaluate_calibration(cal, truth);
        } catch (const std::invalid_argument& e) {
          throw InputError(fmt::format("{}: {}", args.calibration_path, e.what()));
        }
      },
      calibration);
  nlohmann::json out = metrics_to_json(metrics);
  out["planar"] = std::holds_alternative<Calibration<2>>(calibration);
  if (args.noise_sigma) {
    // One recording's errors over the RMS bounds: about 1 for an efficient solver, noisy for one trial.
    const CramerRaoBound bound = bound_for(truth_document, args.truth_path, *args.noise_sigma);
    out["cramer_rao"] = {{"noise_sigma", *args.noise_sigma},
                         {"offset_rms", bound.offset_rms},
                         {"shape_rms", bound.shape_rms},
                         {"magnitude_rms", bound.magnitude_rms}};
    out["over_bound"] = {{"offset", metrics.offset_error / bound.offset_rms},
                         {"shape", metrics.shape_error / bound.shape_rms},
                         {"magnitude", metrics.magnitude_rms_error / bound.magnitude_rms}};
  }
  // Against an IMU truth: scored in the body frame with no rotation fitted (an unaligned calibration shows
  // what its mount error costs a compass).
  const nlohmann::json calibration_document = read_json_file(args.calibration_path);
  const bool aligned = calibration_document.is_object() && calibration_document.value("frame", "") == "accelerometer";
  if (truth.alignment && std::holds_alternative<Calibration<3>>(calibration)) {
    const Calibration<3>& cal = std::get<Calibration<3>>(calibration);
    const BodyFrameMetrics body = evaluate_body_frame(cal, truth);
    out["body_frame"] = {{"rotation_error_deg", body.rotation_error_deg},
                         {"heading_rms_error_deg", body.heading_rms_error_deg},
                         {"heading_max_error_deg", body.heading_max_error_deg},
                         {"aligned", aligned}};
    const Scenario scenario = scenario_from_json(truth_document["scenario"], args.truth_path + ": scenario");
    const Recording recording = simulate(scenario);
    // The dip spread: the angle between gravity and the corrected field over the recording's samples.
    out["body_frame"]["dip_spread_deg"] =
        standard_deviation(gravity_field_angles_deg(cal, recording.raw, recording.accel));
    if (args.noise_sigma) {
      const double inclination = rad_to_deg(std::atan2(truth.field_vector(2), truth.horizontal_field()));
      const AlignmentBound bound = alignment_cramer_rao_bound(
          recording.truth.body_calibration(), *recording.truth.alignment * recording.body_field, recording.up,
          inclination, *args.noise_sigma, std::max(scenario.imu.accel_noise, 1e-12) / scenario.imu.gravity);
      if (bound.valid) {
        out["cramer_rao"]["rotation_rms_deg"] = bound.rotation_rms_deg;
        out["over_bound"]["rotation"] = body.rotation_error_deg / bound.rotation_rms_deg;
      }
    }
  } else if (aligned) {
    throw InputError(
        fmt::format("{}: an aligned calibration (frame accelerometer), and {} has no body frame: score it "
                    "against the truth of a scenario with an imu section",
                    args.calibration_path, args.truth_path));
  }
  emit(args.output_path, out.dump(2) + "\n");
  return 0;
}

namespace {

constexpr const char* kTrialsFile = "trials.json";

// What compare -o DIR writes: results.csv, results.json, SUMMARY.md (deterministic) and time.csv (timings
// differ from run to run: their own file, with "time" in its name); a shard writes trials.json alone.
std::vector<std::string> comparison_files(const std::string& dir_name, bool shard) {
  const std::filesystem::path dir(dir_name);
  if (shard) return {(dir / kTrialsFile).string()};
  return {(dir / "results.csv").string(), (dir / "results.json").string(), (dir / "SUMMARY.md").string(),
          (dir / "time.csv").string()};
}

// Before any work: the folder can be made or is one, and no file in it is a directory or an input.
void check_comparison_outputs(const std::string& dir, bool shard, const std::vector<std::string>& inputs) {
  check_output_directory(dir);
  if (std::filesystem::is_directory(dir)) check_output_paths(comparison_files(dir, shard), inputs);
}

// The comparison's files, as one set.
void write_comparison(const std::string& dir_name, const TrialResults& trials) {
  const std::vector<ComparisonRow> rows = reduce_trials(trials);
  const std::vector<std::string> files = comparison_files(dir_name, false);
  OutputSet outputs;
  outputs.add_directory(dir_name);
  outputs.add(files[0], comparison_csv(rows));
  outputs.add(files[1], comparison_json(trials.experiment, trials.description, rows).dump(2) + "\n");
  outputs.add(files[2], comparison_markdown(trials.experiment, trials.description, rows));
  outputs.add(files[3], comparison_time_csv(rows));
  outputs.commit();
}

// The folder a file's relative references resolve against.
std::string directory_of(const std::string& path) {
  const std::string dir = std::filesystem::path(path).parent_path().string();
  return dir.empty() ? "." : dir;
}

// The progress of run_trials on stderr (the library prints nothing): a terminal gets one line rewritten in place
// every 8 trials, a log (CI) a new line every kLogProgressS and at the end. Called one report at a time.
class TrialProgressPrinter {
 public:
  void report(const TrialProgress& p) {
    reported_ = true;
    const bool last = p.finished == p.total;
    const double left = p.elapsed_s / static_cast<double>(p.finished) * static_cast<double>(p.total - p.finished);
    if (terminal_) {
      if (p.finished % 8 == 0 || last)
        fmt::print(stderr, "\r{}: {}/{} trials, {:.0f} s left   ", p.experiment, p.finished, p.total, left);
      return;
    }
    if (p.finished <= last_logged_ || (!last && p.elapsed_s - last_logged_s_ < kLogProgressS)) return;
    last_logged_s_ = p.elapsed_s;
    last_logged_ = p.finished;
    if (last) {
      fmt::print(stderr, "{}: {}/{} trials done in {:.0f} s\n", p.experiment, p.finished, p.total, p.elapsed_s);
    } else {
      fmt::print(stderr, "{}: {}/{} trials, {:.0f} s left\n", p.experiment, p.finished, p.total, left);
    }
  }
  // After the trials: ends the terminal's line. After a failure, only when a trial ran (the line was begun).
  void finish() const {
    if (terminal_) fmt::print(stderr, "\n");
  }
  void finish_after_failure() const {
    if (reported_) finish();
  }

 private:
  static constexpr double kLogProgressS = 5.0;
  const bool terminal_ = ::isatty(STDERR_FILENO) != 0;
  double last_logged_s_ = 0.0;
  std::size_t last_logged_ = 0;
  bool reported_ = false;
};

}  // namespace

int run_compare(const CompareArgs& args) {
  if (!args.output_dir.empty()) check_comparison_outputs(args.output_dir, !args.shard.empty(), {args.experiment_path});
  const nlohmann::json document = read_json_file(args.experiment_path);
  if (is_online_experiment(document)) {
    // Streaming estimators under drift (compare/online.hpp): its own outputs, cheap enough not to shard.
    if (!args.shard.empty())
      throw InputError(fmt::format("{}: an online experiment (\"track\") does not shard", args.experiment_path));
    const OnlineOutputs online =
        run_online_experiment(document, args.experiment_path, directory_of(args.experiment_path), args.trials);
    if (args.output_dir.empty()) {
      emit("", online.summary_md);
      return 0;
    }
    const std::filesystem::path dir(args.output_dir);
    OutputSet outputs;
    outputs.add_directory(args.output_dir);
    outputs.add((dir / "results.csv").string(), online.results_csv);
    outputs.add((dir / "results.json").string(), online.results_json);
    outputs.add((dir / "timeline.csv").string(), online.timeline_csv);
    outputs.add((dir / "SUMMARY.md").string(), online.summary_md);
    outputs.add((dir / "time.csv").string(), online.time_csv);
    outputs.commit();
    return 0;
  }
  const bool over_recordings = is_recordings_experiment(document);  // compare/recordings.hpp
  const Experiment experiment =
      over_recordings ? Experiment{}
                      : experiment_from_json(document, args.experiment_path, directory_of(args.experiment_path));
  ComparisonOptions options;
  options.trials = args.trials;
  options.threads = args.threads;
  TrialProgressPrinter printer;
  options.progress = [&printer](const TrialProgress& progress) { printer.report(progress); };
  if (!args.shard.empty()) {
    int i = 0, n = 0;
    char slash = 0, extra = 0;
    std::istringstream in(args.shard);
    if (!(in >> i >> slash >> n) || slash != '/' || (in >> extra) || n < 1 || i < 1 || i > n) {
      throw InputError(fmt::format("--shard '{}': expected i/n with 1 <= i <= n, e.g. 2/4", args.shard));
    }
    if (args.output_dir.empty()) throw InputError("--shard needs -o DIR (the shard's trials.json goes there)");
    options.shard = i;
    options.shard_count = n;
  }
  if (over_recordings) return run_compare_recordings(args, document, options.shard, options.shard_count);
  const TrialResults trials = [&] {
    try {
      TrialResults results = run_trials(experiment, options);
      printer.finish();
      return results;
    } catch (...) {
      printer.finish_after_failure();
      throw;
    }
  }();
  if (!args.shard.empty()) {  // 1/1 too: what merge needs
    OutputSet outputs;
    outputs.add_directory(args.output_dir);
    outputs.add(comparison_files(args.output_dir, true)[0], trials_to_json(trials).dump() + "\n");
    outputs.commit();
    return 0;
  }
  if (args.output_dir.empty()) {
    emit("", comparison_markdown(trials.experiment, trials.description, reduce_trials(trials)));
    return 0;
  }
  write_comparison(args.output_dir, trials);
  return 0;
}

int run_merge(const MergeArgs& args) {
  std::vector<TrialResults> shards;
  std::vector<std::string> sources;
  for (const auto& dir : args.shard_dirs) sources.push_back((std::filesystem::path(dir) / kTrialsFile).string());
  check_comparison_outputs(args.output_dir, false, sources);
  std::vector<nlohmann::json> documents;
  for (const auto& source : sources) documents.push_back(read_json_file(source));
  if (!documents.empty() && is_recording_trials(documents.front()))
    return run_merge_recordings(args, documents, sources);
  for (std::size_t k = 0; k < sources.size(); ++k) shards.push_back(trials_from_json(documents[k], sources[k]));
  write_comparison(args.output_dir, merge_trials(shards, sources));
  return 0;
}

int run_check(const CheckArgs& args) {
  const JsonDocument document = read_json_document(args.baseline_path);
  validate_baseline(document, !args.update);
  const nlohmann::json& baseline = document.value;
  const std::string base_dir = directory_of(args.baseline_path);
  if (args.update) {
    // Standard output is written before the rename: when it fails, the old baseline stays.
    OutputSet outputs;
    outputs.add(args.baseline_path, make_baseline(baseline, args.baseline_path, base_dir).dump(2) + "\n");
    outputs.add("", fmt::format("{}: rewritten from the current code\n", args.baseline_path));
    outputs.commit();
    return 0;
  }
  const CheckReport report = check_baseline(baseline, args.baseline_path, base_dir);
  std::string text;
  for (const auto& line : report.accuracy_changes) text += fmt::format("accuracy changed: {}\n", line);
  for (const auto& line : report.slowdowns) text += fmt::format("slower: {}\n", line);
  for (const auto& line : report.notes) text += fmt::format("checked: {}\n", line);
  text += report.passed() ? "check passed\n"
                          : fmt::format(
                                "check FAILED: {} accuracy changes, {} slowdowns (if intended, refresh with "
                                "`magbench check --update {}` and commit it)\n",
                                report.accuracy_changes.size(), report.slowdowns.size(), args.baseline_path);
  emit("", text);
  return report.passed() ? 0 : kExitGateFailed;
}

int run_methods(bool verbose) {
  std::string text;
  for (const auto& solver : registered_solvers()) {
    std::vector<std::string> kinds;
    for (const FitKind k : solver->fit_kinds()) kinds.emplace_back(fit_kind_name(k));
    text += fmt::format("{:<12} {}\n", solver->name(), solver->description());
    if (!verbose) continue;
    text +=
        fmt::format("{:<12}   fits: {} (default {}); 3-D: {}; planar: {}\n", "", fmt::join(kinds, ", "), kinds.front(),
                    solver->supports_spatial() ? "yes" : "no", solver->supports_planar() ? "yes" : "no");
    if (const char* units = solver->working_units(); units != nullptr) {
      text += fmt::format("{:<12}   works in {}, as the firmware does: needs the data's units (--units)\n", "", units);
    }
    const auto specs = solver->option_specs();
    if (specs.empty()) text += fmt::format("{:<12}   options: none\n", "");
    for (const auto& spec : specs) {
      text += fmt::format("{:<12}   --opt {}={} (default; {}): {}\n", "", spec.key, spec.default_value, spec.allowed(),
                          spec.description);
    }
    text += fmt::format("{:<12}   precision=float: {}\n", "", solver->float_precision_scope());
    if (const auto memory = solver->working_memory(kMcuBufferSamples, Precision::kFloat)) {
      const auto in_double = solver->working_memory(kMcuBufferSamples, Precision::kDouble);
      text += fmt::format("{:<12}   RAM at buffer {}: {} bytes (float), {} bytes (double); {}\n", "", kMcuBufferSamples,
                          memory->total(), in_double ? in_double->total() : 0, memory->basis);
    } else {
      text += fmt::format("{:<12}   RAM at buffer {}: not computed for this method\n", "", kMcuBufferSamples);
    }
  }
  if (verbose) {
    text += fmt::format("{:<12} {}", "external:PATH", external_protocol_summary());
    const auto external_specs = external_option_specs();
    for (const auto& spec : external_specs) {
      text += fmt::format("{:<12}   --opt {}={} (default; {}): {}\n", "", spec.key, spec.default_value, spec.allowed(),
                          spec.description);
    }
    text += "every method also accepts (embedded constraints, docs/embedded.md):\n";
    for (const auto& spec : embedded_option_specs()) {
      text += fmt::format("{:<12}   --opt {}={} (default; {}): {}\n", "", spec.key, spec.default_value, spec.allowed(),
                          spec.description);
    }
  }
  emit("", text);
  return 0;
}

}  // namespace magbench::cli
