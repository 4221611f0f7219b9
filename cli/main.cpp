// magbench: simulate, calibrate and evaluate three-axis magnetometer calibrations.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include <iostream>

#include "cli/commands.hpp"
#include "cli/plot.hpp"
#include "magbench/models/types.hpp"
#include "magbench/simulate/scenario.hpp"
#include "magbench/solvers/solver.hpp"

namespace {

// CLI11's own number checks let nan and inf through and print their bounds with 300 digits; these parse
// the text exactly (std::from_chars: no sign wrap-around, no silent rounding) and say the range readably.
std::string finite_number_problem(const std::string& text, double low, double high, bool low_open) {
  double value = 0.0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  const bool bounded = std::isfinite(high);
  const std::string range = bounded              ? fmt::format("in {}{:g} .. {:g}]", low_open ? "(" : "[", low, high)
                            : std::isfinite(low) ? fmt::format("{} {:g}", low_open ? ">" : ">=", low)
                                                 : std::string();
  if (error == std::errc::result_out_of_range) return fmt::format("{} is beyond double's range", text);
  if (error != std::errc() || end != text.data() + text.size() || !std::isfinite(value)) {
    return fmt::format("expected a finite number{}{}, not '{}'", range.empty() ? "" : " ", range, text);
  }
  if (value < low || value > high || (low_open && value == low)) {
    return fmt::format("{} is {} {}", text, bounded ? "outside" : "not", bounded ? range.substr(3) : range);
  }
  return {};
}

CLI::Validator number_in(double low, double high, bool low_open, const std::string& name) {
  return CLI::Validator([=](std::string& text) { return finite_number_problem(text, low, high, low_open); }, name);
}

const CLI::Validator kFiniteNumber = number_in(-HUGE_VAL, HUGE_VAL, false, "FINITE");
const CLI::Validator kPositiveNumber = number_in(0.0, HUGE_VAL, true, "POSITIVE");
const CLI::Validator kFieldMagnitude =
    number_in(magbench::kSmallestField, magbench::kLargestField, false,
              fmt::format("in {:g} .. {:g}", magbench::kSmallestField, magbench::kLargestField));

// A whole number, digits only, within [low, high]: "-1" is not wrapped to 2^64 - 1, "1.5" not cut to 1.
CLI::Validator whole_number_in(std::uint64_t low, std::uint64_t high) {
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        std::uint64_t value = 0;
        const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
        const bool digits = !text.empty() && text.find_first_not_of("0123456789") == std::string::npos;
        if (!digits || error != std::errc() || end != text.data() + text.size() || value < low || value > high) {
          return fmt::format("expected a whole number in {} .. {}, not '{}'", low, high, text);
        }
        return {};
      },
      fmt::format("INT in {} .. {}", low, high));
}

const CLI::Validator kCount = whole_number_in(1, INT_MAX);

// The positional recording and how to read it, the same for every command that reads one.
void add_recording_options(CLI::App* command, magbench::cli::RecordingArgs& args) {
  command
      ->add_option("file", args.input_path,
                   "Recording: CSV or whitespace-separated text (detected), '#' comments and blank lines skipped; - "
                   "for standard input")
      ->required();
  command
      ->add_option("--columns", args.columns,
                   "Columns by name (mx,my,mz) or number from 1 (4,5,6); default x,y,z, else mx,my,mz")
      ->delimiter(',');
  command->add_option("--scale", args.scale, "Multiply every value, e.g. 0.15 for counts to microtesla")
      ->check(kFiniteNumber)
      ->capture_default_str();
  command->add_flag("--keep-repeats", args.keep_repeats,
                    "Keep rows equal to the row before (sample-and-hold repeats are collapsed by default)");
}

// A message as the terminal may show it: bytes of a file in it (a field quoted from a recording) could be
// escape sequences that move the cursor or retitle the window. Control characters (C0, DEL, C1) and bytes
// that are not UTF-8 become \xNN; valid UTF-8 text passes.
std::string printable(std::string_view message) {
  std::string out;
  for (std::size_t i = 0; i < message.size();) {
    const auto byte = static_cast<unsigned char>(message[i]);
    std::size_t length = byte < 0x80             ? 1
                         : (byte & 0xE0) == 0xC0 ? 2
                         : (byte & 0xF0) == 0xE0 ? 3
                         : (byte & 0xF8) == 0xF0 ? 4
                                                 : 0;
    bool valid = length > 0 && i + length <= message.size() && !(length == 2 && byte < 0xC2) && !(byte > 0xF4);
    for (std::size_t k = 1; valid && k < length; ++k)
      valid = (static_cast<unsigned char>(message[i + k]) & 0xC0) == 0x80;
    const bool c1 = valid && length == 2 && byte == 0xC2 && static_cast<unsigned char>(message[i + 1]) < 0xA0;
    if (!valid || c1 || byte < 0x20 || byte == 0x7F) {
      out += fmt::format("\\x{:02x}", byte);
      i += 1;
      continue;
    }
    out.append(message.substr(i, length));
    i += length;
  }
  return out;
}

// --site, --date and --model: the reference field from the World Magnetic Model (cli/field_command.cpp).
void add_site_options(CLI::App* command, magbench::cli::SiteArgs& args, bool with_units) {
  const std::string units =
      with_units ? "; needs --units, gives the total field in those units (the horizontal one with --planar)" : "";
  command->add_option("--site", args.site,
                      "LAT,LON[,ALT_M]: geodetic degrees and metres above the WGS84 ellipsoid, for the World Magnetic "
                      "Model's field" +
                          units);
  command->add_option("--date", args.date, "YYYY-MM-DD of --site's field (default today, UTC)");
  command->add_option("--model", args.model,
                      "World Magnetic Model for --site: WMM2025 or WMM2015 (default: the one valid on the date)");
}

}  // namespace

int main(int argc, char** argv) {
  using namespace magbench::cli;
  CLI::App app{"MagBench: calibrates three-axis magnetometers and compares calibration algorithms."};
  app.require_subcommand(1);
  app.set_version_flag("--version", "magbench 0.1.0");

  SimulateArgs sim;
  CLI::App* simulate = app.add_subcommand("simulate", "Simulate a sensor recording from a scenario JSON file");
  simulate->add_option("scenario", sim.scenario_path, "Scenario JSON file (see simulate/scenarios/README.md)")
      ->required();
  simulate->add_option("--seed", sim.seed, "Random seed, a whole number in 0 .. 2^53 - 1 (overrides the scenario's)")
      ->check(whole_number_in(0, magbench::kLargestSeed));
  simulate->add_option("--samples", sim.samples, "Number of samples (overrides the scenario's)")->check(kCount);
  simulate->add_option("--set", sim.overrides, "Override a scenario field: path=value, e.g. noise.sigma=0.1")
      ->allow_extra_args(false);
  simulate->add_option("-o,--output", sim.output_path, "Raw samples CSV (default: stdout)");
  simulate->add_option("--truth", sim.truth_path, "Write the truth (error model, true calibration) as JSON");

  CalibrateArgs cal;
  cal.method = "als";  // consistent under noise and partial coverage, one pass (README: Real recordings)
  CLI::App* calibrate = app.add_subcommand("calibrate", "Calibrate a recording; prints the calibration as JSON");
  add_recording_options(calibrate, cal.recording);
  calibrate->add_option("--method", cal.method, "Solver name (see `magbench methods`)")->capture_default_str();
  calibrate->add_option("--field", cal.field, "Reference field magnitude; without it W has unit determinant")
      ->check(kFieldMagnitude);
  add_site_options(calibrate, cal.site, true);
  calibrate->add_option("--fit", cal.fit, "Fit kind: eye, diag or full (sym); default: the method's");
  calibrate->add_flag("--planar", cal.planar, "2-D calibration of rotation in a horizontal plane (columns x,y)");
  // One value per --opt (and per --set), so a positional file may follow.
  calibrate->add_option("--opt", cal.options, "Solver option key=value (repeatable; see `magbench methods --verbose`)")
      ->allow_extra_args(false);
  calibrate
      ->add_option("--threads", cal.threads,
                   "Threads of the pass over the samples (default: every core from 100000 samples on, else 1); "
                   "the output does not depend on it")
      ->check(whole_number_in(1, magbench::kMaxThreads));
  calibrate->add_option("--canonical", cal.canonical, "Form of the matrix: symmetric or upper")
      ->check(CLI::IsMember({"symmetric", "upper"}))
      ->capture_default_str();
  calibrate->add_option("-o,--output", cal.output_path, "Write the JSON here instead of stdout");
  calibrate->add_flag("--timing", cal.timing, "Add the solver's wall time (wall_time_s) to the output");
  calibrate->add_option("--emit", cal.emit, "Output format: json, c, ardupilot, px4, matlab, magneto or motioncal")
      ->capture_default_str();
  calibrate->add_flag(
      "--gates", cal.gates,
      "Firmware acceptance checks (ArduPilot, PX4, MotionCal): a table on stderr, \"gates\" in the JSON");
  calibrate->add_flag("-q,--quiet", cal.quiet, "No human summary (method, samples, field, spread, advice) on stderr");
  calibrate->add_option(
      "--units", cal.units,
      "Units of the data: nT, uT, mG or G (recorded as \"units\"; for the gates' absolute limits and the "
      "ardupilot/px4/motioncal exports, which need them)");
  calibrate
      ->add_option("--accel", cal.accel_columns,
                   "Accelerometer columns (names or numbers from 1), any unit: W in the accelerometer frame "
                   "(default: ax,ay,az or acc_x,acc_y,acc_z when the header has them)")
      ->delimiter(',')
      ->allow_extra_args(false);
  calibrate
      ->add_option("--gyro", cal.gyro_columns, "Gyroscope columns (names or numbers): samples turning fast are dropped")
      ->delimiter(',')
      ->allow_extra_args(false);
  calibrate->add_option("--gyro-units", cal.gyro_units, "Units of the gyroscope columns")
      ->check(CLI::IsMember({"rad/s", "deg/s"}))
      ->capture_default_str();
  calibrate->add_option("--time", cal.time_column, "Time column (seconds; name or number): must increase");
  calibrate->add_flag("--no-accel", cal.no_accel, "Do not align to accelerometer columns found in the header");
  calibrate->add_flag("--gyro-constraint", cal.gyro_constraint,
                      "Add the gyroscope's constant-field constraint to the alignment (needs --gyro and --time; for "
                      "platforms that mostly yaw, docs/alignment.md section 10)");
  calibrate->add_option(
      "--plot", cal.plot_prefix,
      "Write PREFIX.csv (raw and corrected samples) and PREFIX.png/.svg (projections before and after, "
      "magnitude histograms, coverage map)");

  EvaluateArgs eval;
  CLI::App* evaluate = app.add_subcommand("evaluate", "Score a calibration against a simulation's truth");
  evaluate->add_option("calibration", eval.calibration_path, "Calibration JSON (from calibrate)")->required();
  evaluate->add_option("truth", eval.truth_path, "Truth JSON (from simulate --truth)")->required();
  evaluate
      ->add_option("--noise", eval.noise_sigma,
                   "Noise sigma per axis, raw units: also report the Cramer-Rao bounds and each error over its bound")
      ->check(kPositiveNumber);
  evaluate->add_option("-o,--output", eval.output_path, "Write the JSON here instead of stdout");

  CompareArgs cmp;
  CLI::App* compare = app.add_subcommand("compare", "Monte-Carlo comparison of solvers over an experiment's grid");
  compare->add_option("experiment", cmp.experiment_path, "Experiment JSON (see bench/experiments/README.md)")
      ->required();
  compare->add_option("--trials", cmp.trials, "Trials per cell (default: the experiment's)")->check(kCount);
  compare->add_option("--threads", cmp.threads, "Worker threads (default: every core); results do not depend on it")
      ->check(kCount);
  compare->add_option(
      "-o,--output", cmp.output_dir,
      "Directory for results.csv, results.json, SUMMARY.md and time.csv (default: SUMMARY.md on stdout)");
  compare->add_option("--shard", cmp.shard,
                      "i/n: run the i-th of n deterministic slices of the trials into DIR/trials.json "
                      "(combine with `magbench merge`)");

  MergeArgs mrg;
  CLI::App* merge =
      app.add_subcommand("merge", "Combine the trials of `compare --shard` runs into the unsharded outputs");
  merge->add_option("shards", mrg.shard_dirs, "Shard output directories")->required();
  merge->add_option("-o,--output", mrg.output_dir, "Directory for the combined outputs")->required();

  CheckArgs chk;
  CLI::App* check =
      app.add_subcommand("check", "Regression gate: rerun the baseline's cells and time ratios; exit 3 on a change");
  check->add_option("baseline", chk.baseline_path, "Baseline JSON (results/baseline.json)")->required();
  check->add_flag("--update", chk.update, "Rewrite the baseline from the current code (on purpose only; commit it)");

  bool verbose = false;
  CLI::App* methods = app.add_subcommand("methods", "List the registered solvers");
  methods->add_flag("-v,--verbose", verbose, "Also list each solver's fit kinds and options");

  ApplyArgs app_args;
  CLI::App* apply = app.add_subcommand("apply", "Apply a calibration to a recording; writes corrected samples as CSV");
  apply
      ->add_option("calibration", app_args.calibration_path,
                   "Calibration: the JSON of calibrate or any --emit format (detected); - for standard input")
      ->required();
  add_recording_options(apply, app_args.recording);
  apply->add_option("-o,--output", app_args.output_path, "Write the CSV here instead of stdout");
  apply->add_option("--units", app_args.units,
                    "Units of the recording: nT, uT, mG or G (default: those recorded with the calibration)");

  InspectArgs insp;
  CLI::App* inspect = app.add_subcommand("inspect",
                                         "Data-quality report of a recording: coverage, motion, conditioning, "
                                         "outliers, repeats, saturation, with advice");
  add_recording_options(inspect, insp.recording);
  inspect->add_flag("--planar", insp.planar, "2-D data (rotation in a horizontal plane, columns x,y)");
  inspect->add_option("--field", insp.field, "Reference field magnitude, when known")->check(kFieldMagnitude);
  add_site_options(inspect, insp.site, true);
  inspect->add_option("--units", insp.units, "Units of the data: nT, uT, mG or G (for --site)");
  inspect->add_flag("--json", insp.json, "Print the report as JSON");
  inspect->add_flag("--mcu", insp.mcu,
                    "Also inspect the samples a microcontroller keeps: float, a 650-sample buffer "
                    "(docs/embedded.md)");
  inspect->add_option("-o,--output", insp.output_path, "Write the report here instead of stdout");
  inspect->add_option(
      "--plot", insp.plot_prefix,
      "Write PREFIX.csv (raw and corrected samples) and PREFIX.png/.svg (projections, magnitude histogram)");

  RecommendArgs recm;
  CLI::App* recommend = app.add_subcommand("recommend",
                                           "Rank every solver on a recording (cross-validated, and on simulated "
                                           "recordings like it) and recommend one");
  add_recording_options(recommend, recm.recording);
  recommend->add_option("--field", recm.field, "Reference field magnitude, when known")->check(kFieldMagnitude);
  add_site_options(recommend, recm.site, true);
  recommend->add_option("--budget-us", recm.budget_us, "Time per calibration the product can afford, microseconds")
      ->check(kPositiveNumber);
  recommend->add_option("--trials", recm.trials, "Simulated recordings per solver")
      ->check(kCount)
      ->capture_default_str();
  recommend->add_flag("--planar", recm.planar,
                      "2-D recording (rotation in a horizontal plane, columns x,y): planar solvers");
  recommend->add_flag("--mcu", recm.mcu,
                      "Rank under microcontroller constraints: precision=float, a 650-sample buffer "
                      "(docs/embedded.md)");
  recommend->add_flag("--json", recm.json, "Print the ranking as JSON");
  recommend->add_option("-o,--output", recm.output_path, "Write the ranking here instead of stdout");
  recommend->add_option("--units", recm.units,
                        "Units of the data: nT, uT, mG or G (for --site); the firmware emulations (ardupilot, px4, "
                        "motioncal) are ranked too");
  recommend->add_option(
      "--firmware", recm.firmware,
      "A firmware emulation (ardupilot, px4 or motioncal): what it gets on this recording against the "
      "recommended solver (needs --units)");
  recommend
      ->add_option("--also", recm.also,
                   "A method ranked besides the registered ones, e.g. external:PATH, your own program "
                   "(docs/external.md); repeatable")
      ->take_all();

  TrackArgs trk;
  CLI::App* track =
      app.add_subcommand("track", "Online calibration: the calibration after every K samples of a recording, as CSV");
  add_recording_options(track, trk.recording);
  track
      ->add_option("--method", trk.method,
                   "Solver that streams its moments: als, ellipsoid, merayo, iterative; or iterative with --opt "
                   "window=stream, one "
                   "iteration per completed window of window_size samples (no --half-life)")
      ->capture_default_str();
  track->add_option("--field", trk.field, "Reference field magnitude; without it W has unit determinant");
  track->add_option("--fit", trk.fit, "Fit kind: eye, diag or full (sym); default: the method's");
  track->add_flag("--planar", trk.planar, "2-D calibration of rotation in a horizontal plane (columns x,y)");
  track->add_option("--opt", trk.options, "Solver option key=value (repeatable)")->allow_extra_args(false);
  track->add_option("--half-life", trk.half_life,
                    "Forgetting half-life in samples (default: none, the batch answer at the end; not with iterative's "
                    "window=stream, whose window forgets)");
  track->add_option("--every", trk.every, "Samples between rows (and a row at the last sample)")
      ->check(kCount)
      ->capture_default_str();
  track
      ->add_option("--drift", trk.drift,
                   "Offset drift model: none, or ramp (a Kalman filter on offset and rate; needs --half-life)")
      ->capture_default_str();
  track->add_option("-o,--output", trk.output_path, "Write the CSV here instead of stdout");

  FieldArgs fld;
  CLI::App* field =
      app.add_subcommand("field", "The World Magnetic Model's field at a place and date (WMM2025, WMM2015)");
  add_site_options(field, fld.site, false);
  field->get_option("--site")->required();
  field->add_flag("--json", fld.json, "Print the field as JSON");
  field->add_option("-o,--output", fld.output_path, "Write it here instead of stdout");

  // CLI11 would only say that a subcommand is required; name the one that is not known.
  if (argc > 1 && argv[1][0] != '-') {
    std::vector<std::string> names;
    for (const CLI::App* sub : app.get_subcommands({})) names.push_back(sub->get_name());
    if (std::find(names.begin(), names.end(), argv[1]) == names.end()) {
      std::cerr << fmt::format("magbench: unknown command '{}'; commands: {}\n", argv[1], fmt::join(names, ", "));
      return kExitBadInput;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitBadInput;
  }
  try {
    if (*simulate) return run_simulate(sim);
    if (*field) return run_field(fld);
    if (*calibrate) return run_calibrate(cal);
    if (*evaluate) return run_evaluate(eval);
    if (*compare) return run_compare(cmp);
    if (*merge) return run_merge(mrg);
    if (*check) return run_check(chk);
    if (*methods) return run_methods(verbose);
    if (*apply) {
      app_args.scale_given = apply->count("--scale") > 0;
      return run_apply(app_args);
    }
    if (*inspect) return run_inspect(insp);
    if (*recommend) return run_recommend(recm);
    if (*track) return run_track(trk);
  } catch (const magbench::InputError& e) {
    std::cerr << "magbench: " << printable(e.what()) << "\n";
    return kExitBadInput;
  } catch (const ToolError& e) {
    std::cerr << "magbench: " << printable(e.what()) << "\n";
    return kExitInternalError;
  } catch (const std::exception& e) {
    std::cerr << "magbench: internal error: " << printable(e.what()) << "\n";
    return kExitInternalError;
  } catch (...) {
    std::cerr << "magbench: internal error: an exception of unknown type\n";
    return kExitInternalError;
  }
  return kExitBadInput;
}
