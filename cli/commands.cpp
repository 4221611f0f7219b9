#include "cli/commands.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cstdio>
#include <filesystem>
#include <optional>
#include <string_view>
#include <sstream>
#include <iostream>

#include "compare/check.hpp"
#include "compare/experiment.hpp"
#include "firmware/exports.hpp"
#include "firmware/gates.hpp"
#include "io/atomic_file.hpp"
#include "io/csv.hpp"
#include "io/json_io.hpp"
#include "models/cramer_rao.hpp"
#include "simulate/simulator.hpp"
#include "solvers/registry.hpp"

namespace magbench::cli {

void emit(const std::string& path, const std::string& text) {
  if (!path.empty()) {
    write_file_atomically(path, text);
    return;
  }
  std::cout << text << std::flush;
  if (!std::cout) throw InputError("cannot write to standard output");
}

int run_simulate(const SimulateArgs& args) {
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
  if (recording.time_s.empty()) {
    csv = format_csv({"x", "y", "z"}, recording.raw);
  } else {
    Eigen::MatrixXd rows(4, recording.raw.cols());
    rows.row(0) = Eigen::Map<const Eigen::RowVectorXd>(recording.time_s.data(), recording.raw.cols());
    rows.bottomRows(3) = recording.raw;
    csv = format_csv({"t", "x", "y", "z"}, rows);
  }
  // The truth first: a raw file on disk always has its truth beside it.
  if (!args.truth_path.empty()) write_file_atomically(args.truth_path, truth_to_json(scenario, recording).dump(2) + "\n");
  emit(args.output_path, csv);
  return 0;
}

SampleTable read_recording(const RecordingArgs& args, int dim) {
  ReadOptions options;
  options.scale = args.scale;
  options.collapse_repeats = !args.keep_repeats;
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
  return read_samples(args.input_path, options);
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

template <int Dim>
int calibrate_with(const Solver& solver, const SampleTable& table, const SolverOptions& options, const CalibrateArgs& args) {
  const std::string& path = args.recording.input_path;
  const Samples<Dim> samples = table.values;
  const SolverSummary<Dim> summary = solver.solve(samples, options);
  if (summary.status == SolverStatus::kInvalidInput) {
    std::cerr << fmt::format("magbench calibrate: {}: {}\n", path, summary.message);
    return kExitBadInput;
  }
  if (!summary.converged()) {
    std::cerr << fmt::format("magbench calibrate: {}: method '{}' failed: {}\n", path, solver.name(), summary.BriefReport());
    return kExitSolverFailed;
  }
  const CanonicalForm form = args.canonical == "upper" ? CanonicalForm::kUpperTriangular : CanonicalForm::kSymmetric;
  nlohmann::json out = summary_to_json<Dim>(summary, samples, solver.name(), form);
  out["input"] = input_to_json(table, args.recording);
  if (args.timing) out["wall_time_s"] = summary.wall_time_s;
  if constexpr (Dim == 3) {
    if (args.gates) {
      const std::optional<double> gauss = args.units.empty() ? std::nullopt : std::optional(gauss_per_unit(args.units));
      const GateReport report = evaluate_gates(summary.calibration, samples, gauss);
      out["gates"] = gates_to_json(report);
      std::cerr << gates_table(report);
    }
    const ExportFormat format = parse_export_format(args.emit);
    if (format != ExportFormat::kJson) {
      const std::string provenance = fmt::format("method {}, {} samples of {}", solver.name(), summary.samples,
                                                 std::filesystem::path(path).filename().string());
      emit(args.output_path, export_calibration(to_canonical(summary.calibration, form), format, provenance));
      return 0;
    }
  }
  emit(args.output_path, out.dump(2) + "\n");
  return 0;
}

}  // namespace

int run_calibrate(const CalibrateArgs& args) {
  const Solver& solver = find_solver(args.method);
  const int dim = args.planar ? 2 : 3;
  if (args.planar && (args.gates || args.emit != "json")) {
    throw InputError("--gates and --emit other than json are for 3-D calibrations (the firmware formats are 3-D)");
  }
  parse_export_format(args.emit);
  if (!args.units.empty()) gauss_per_unit(args.units);
  if (args.planar && !solver.supports_planar()) {
    throw InputError(fmt::format("method '{}' has no planar (2-D) version", solver.name()));
  }
  if (!args.planar && !solver.supports_spatial()) {
    throw InputError(fmt::format("method '{}' is planar only: add --planar", solver.name()));
  }

  SolverOptions options;
  options.field_norm = args.field;
  if (args.fit) options.fit_kind = parse_fit_kind(*args.fit);
  options.method_options = args.options;
  OptionValues::parse(solver.option_specs(), args.options, solver.name());  // refuse bad options before reading

  const SampleTable table = read_recording(args.recording, dim);
  if (dim == 2) {
    if (const std::optional<Finding> finding = planarity_finding(args.recording)) {
      std::cerr << fmt::format("magbench calibrate: warning: {}: {}; {}\n", args.recording.input_path, finding->problem,
                               finding->advice);
    }
    return calibrate_with<2>(solver, table, options, args);
  }
  return calibrate_with<3>(solver, table, options, args);
}

int run_apply(const ApplyArgs& args) {
  const std::string text = read_text_file(args.calibration_path);
  const ExportFormat format = detect_export_format(text, args.calibration_path);
  // JSON may hold a planar calibration; the firmware formats are 3-D.
  const AnyCalibration calibration = format == ExportFormat::kJson
                                         ? calibration_from_json(parse_json_text(text, args.calibration_path), args.calibration_path)
                                         : AnyCalibration(import_calibration(text, format, args.calibration_path));
  std::visit(
      [&](const auto& cal) {
        constexpr int dim = std::decay_t<decltype(cal)>::kDim;
        const SampleTable table = read_recording(args.recording, dim);
        const Samples<dim> raw = table.values;
        const std::vector<std::string> header = dim == 2 ? std::vector<std::string>{"x", "y"}
                                                         : std::vector<std::string>{"x", "y", "z"};
        emit(args.output_path, format_csv(header, cal.apply(raw)));
      },
      calibration);
  return 0;
}

namespace {

// The bound for the truth's own sample directions, regenerated from the scenario the truth file records.
CramerRaoBound bound_for(const nlohmann::json& truth_document, const std::string& truth_path, double sigma) {
  if (!truth_document.contains("scenario")) {
    throw InputError(fmt::format("{}: --noise needs the truth file written by `magbench simulate --truth` (its "
                                 "\"scenario\" gives the sample directions the bound depends on)",
                                 truth_path));
  }
  const Recording recording = simulate(scenario_from_json(truth_document["scenario"], truth_path + ": scenario"));
  const Samples<3> noise_free =
      (recording.truth.distortion_matrix * recording.body_field).colwise() + recording.truth.offset;
  const CramerRaoBound bound = cramer_rao_bound(recording.truth.calibration(), noise_free, sigma);
  if (!bound.valid) {
    throw InputError(fmt::format("{}: the samples do not determine every parameter (planar or degenerate "
                                 "directions): the bound is infinite",
                                 truth_path));
  }
  return bound;
}

}  // namespace

int run_evaluate(const EvaluateArgs& args) {
  const AnyCalibration calibration =
      calibration_from_json(read_json_file(args.calibration_path), args.calibration_path);
  const nlohmann::json truth_document = read_json_file(args.truth_path);
  const Truth truth = truth_from_json(truth_document, args.truth_path);
  // The 2-D model holds for a sensor turned level; scoring it against a 3-D recording's truth would
  // report the horizontal channels' errors as if the calibration were meant for that recording.
  const nlohmann::json* pattern = truth_document.is_object() ? &truth_document : nullptr;
  for (const char* key : {"scenario", "sampling", "pattern"}) {
    pattern = pattern && pattern->is_object() && pattern->contains(key) ? &(*pattern)[key] : nullptr;
  }
  if (std::holds_alternative<Calibration<2>>(calibration) && pattern && *pattern != "planar") {
    throw InputError(fmt::format("{}: a planar (2-D) calibration, and {} is the truth of a 3-D recording (sampling "
                                 "pattern {}): score it against the truth of a planar simulation, or calibrate "
                                 "without --planar",
                                 args.calibration_path, args.truth_path, pattern->dump()));
  }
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
  emit(args.output_path, out.dump(2) + "\n");
  return 0;
}

namespace {

// results.csv, results.json, SUMMARY.md (deterministic) and time.csv, each written atomically.
void write_comparison(const std::string& dir_name, const TrialResults& trials) {
  const std::vector<ComparisonRow> rows = reduce_trials(trials);
  std::filesystem::create_directories(dir_name);
  const std::filesystem::path dir(dir_name);
  write_file_atomically((dir / "results.csv").string(), comparison_csv(rows));
  write_file_atomically((dir / "results.json").string(), comparison_json(trials.experiment, trials.description, rows).dump(2) + "\n");
  write_file_atomically((dir / "SUMMARY.md").string(), comparison_markdown(trials.experiment, trials.description, rows));
  // Timings differ from run to run: their own file, with "time" in its name.
  write_file_atomically((dir / "time.csv").string(), comparison_time_csv(rows));
}

constexpr const char* kTrialsFile = "trials.json";

// The folder a file's relative references resolve against.
std::string directory_of(const std::string& path) {
  const std::string dir = std::filesystem::path(path).parent_path().string();
  return dir.empty() ? "." : dir;
}

}  // namespace

int run_compare(const CompareArgs& args) {
  const Experiment experiment =
      experiment_from_json(read_json_file(args.experiment_path), args.experiment_path, directory_of(args.experiment_path));
  ComparisonOptions options{args.trials, args.threads, 1, 1};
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
  const TrialResults trials = run_trials(experiment, options);
  if (!args.shard.empty()) {  // 1/1 too: what merge needs
    std::filesystem::create_directories(args.output_dir);
    write_file_atomically((std::filesystem::path(args.output_dir) / kTrialsFile).string(), trials_to_json(trials).dump() + "\n");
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
  for (const auto& dir : args.shard_dirs) {
    sources.push_back((std::filesystem::path(dir) / kTrialsFile).string());
    shards.push_back(trials_from_json(read_json_file(sources.back()), sources.back()));
  }
  write_comparison(args.output_dir, merge_trials(shards, sources));
  return 0;
}

int run_check(const CheckArgs& args) {
  const JsonDocument document = read_json_document(args.baseline_path);
  validate_baseline(document, !args.update);
  const nlohmann::json& baseline = document.value;
  const std::string base_dir = directory_of(args.baseline_path);
  if (args.update) {
    write_file_atomically(args.baseline_path, make_baseline(baseline, args.baseline_path, base_dir).dump(2) + "\n");
    emit("", fmt::format("{}: rewritten from the current code\n", args.baseline_path));
    return 0;
  }
  const CheckReport report = check_baseline(baseline, args.baseline_path, base_dir);
  std::string text;
  for (const auto& line : report.accuracy_changes) text += fmt::format("accuracy changed: {}\n", line);
  for (const auto& line : report.slowdowns) text += fmt::format("slower: {}\n", line);
  for (const auto& line : report.notes) text += fmt::format("checked: {}\n", line);
  text += report.passed() ? "check passed\n"
                          : fmt::format("check FAILED: {} accuracy changes, {} slowdowns (if intended, refresh with "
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
    text += fmt::format("{:<12}   fits: {} (default {}); 3-D: {}; planar: {}\n", "", fmt::join(kinds, ", "), kinds.front(),
                        solver->supports_spatial() ? "yes" : "no", solver->supports_planar() ? "yes" : "no");
    const auto specs = solver->option_specs();
    if (specs.empty()) text += fmt::format("{:<12}   options: none\n", "");
    for (const auto& spec : specs) {
      text += fmt::format("{:<12}   --opt {}={} (default; {}): {}\n", "", spec.key, spec.default_value, spec.allowed(),
                          spec.description);
    }
  }
  emit("", text);
  return 0;
}

}  // namespace magbench::cli
