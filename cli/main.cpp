// magbench: simulate, calibrate and evaluate three-axis magnetometer calibrations.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <string>
#include <vector>

#include <iostream>

#include "cli/commands.hpp"
#include "models/types.hpp"

int main(int argc, char** argv) {
  using namespace magbench::cli;
  CLI::App app{"MagBench: calibrates three-axis magnetometers and compares calibration algorithms."};
  app.require_subcommand(1);
  app.set_version_flag("--version", "magbench 0.1.0");

  SimulateArgs sim;
  CLI::App* simulate = app.add_subcommand("simulate", "Simulate a sensor recording from a scenario JSON file");
  simulate->add_option("scenario", sim.scenario_path, "Scenario JSON file (see simulate/scenarios/README.md)")->required();
  simulate->add_option("--seed", sim.seed, "Random seed (overrides the scenario's)");
  simulate->add_option("--samples", sim.samples, "Number of samples (overrides the scenario's)")->check(CLI::PositiveNumber);
  simulate->add_option("--set", sim.overrides, "Override a scenario field: path=value, e.g. noise.sigma=0.1")
      ->allow_extra_args(false);
  simulate->add_option("-o,--output", sim.output_path, "Raw samples CSV (default: stdout)");
  simulate->add_option("--truth", sim.truth_path, "Write the truth (error model, true calibration) as JSON");

  CalibrateArgs cal;
  cal.method = "sphere";
  CLI::App* calibrate = app.add_subcommand("calibrate", "Calibrate a recording; prints the calibration as JSON");
  calibrate->add_option("file", cal.input_path, "CSV file with a header row")->required();
  calibrate->add_option("--method", cal.method, "Solver name (see `magbench methods`)")->capture_default_str();
  calibrate->add_option("--field", cal.field, "Reference field magnitude; without it W has unit determinant");
  calibrate->add_option("--fit", cal.fit, "Fit kind: eye, diag or full (sym); default: the method's");
  calibrate->add_flag("--planar", cal.planar, "2-D calibration of rotation in a horizontal plane (columns x,y)");
  calibrate->add_option("--columns", cal.columns, "Columns by name, e.g. mx,my,mz (default x,y,z)")->delimiter(',');
  // One value per --opt (and per --set), so a positional file may follow.
  calibrate->add_option("--opt", cal.options, "Solver option key=value (repeatable; see `magbench methods --verbose`)")
      ->allow_extra_args(false);
  calibrate->add_option("--canonical", cal.canonical, "Form of the matrix: symmetric or upper")
      ->check(CLI::IsMember({"symmetric", "upper"}))
      ->capture_default_str();
  calibrate->add_option("-o,--output", cal.output_path, "Write the JSON here instead of stdout");
  calibrate->add_flag("--timing", cal.timing, "Add the solver's wall time (wall_time_s) to the output");

  EvaluateArgs eval;
  CLI::App* evaluate = app.add_subcommand("evaluate", "Score a calibration against a simulation's truth");
  evaluate->add_option("calibration", eval.calibration_path, "Calibration JSON (from calibrate)")->required();
  evaluate->add_option("truth", eval.truth_path, "Truth JSON (from simulate --truth)")->required();
  evaluate->add_option("--noise", eval.noise_sigma,
                       "Noise sigma per axis, raw units: also report the Cramer-Rao bounds and each error over its bound")
      ->check(CLI::PositiveNumber);
  evaluate->add_option("-o,--output", eval.output_path, "Write the JSON here instead of stdout");

  CompareArgs cmp;
  CLI::App* compare = app.add_subcommand("compare", "Monte-Carlo comparison of solvers over an experiment's grid");
  compare->add_option("experiment", cmp.experiment_path, "Experiment JSON (see bench/experiments/README.md)")->required();
  compare->add_option("--trials", cmp.trials, "Trials per cell (default: the experiment's)")->check(CLI::PositiveNumber);
  compare->add_option("--threads", cmp.threads, "Worker threads (default: every core); results do not depend on it")
      ->check(CLI::PositiveNumber);
  compare->add_option("-o,--output", cmp.output_dir,
                      "Directory for results.csv, results.json, SUMMARY.md and time.csv (default: SUMMARY.md on stdout)");
  compare->add_option("--shard", cmp.shard, "i/n: run the i-th of n deterministic slices of the trials into DIR/trials.json "
                                            "(combine with `magbench merge`)");

  MergeArgs mrg;
  CLI::App* merge = app.add_subcommand("merge", "Combine the trials of `compare --shard` runs into the unsharded outputs");
  merge->add_option("shards", mrg.shard_dirs, "Shard output directories")->required();
  merge->add_option("-o,--output", mrg.output_dir, "Directory for the combined outputs")->required();

  CheckArgs chk;
  CLI::App* check = app.add_subcommand("check", "Regression gate: rerun the baseline's cells and time ratios; exit 1 on a change");
  check->add_option("baseline", chk.baseline_path, "Baseline JSON (results/baseline.json)")->required();
  check->add_flag("--update", chk.update, "Rewrite the baseline from the current code (on purpose only; commit it)");

  bool verbose = false;
  CLI::App* methods = app.add_subcommand("methods", "List the registered solvers");
  methods->add_flag("-v,--verbose", verbose, "Also list each solver's fit kinds and options");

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
    if (*calibrate) return run_calibrate(cal);
    if (*evaluate) return run_evaluate(eval);
    if (*compare) return run_compare(cmp);
    if (*merge) return run_merge(mrg);
    if (*check) return run_check(chk);
    if (*methods) return run_methods(verbose);
  } catch (const magbench::InputError& e) {
    std::cerr << "magbench: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << "magbench: internal error: " << e.what() << "\n";
    return kExitSolverFailed;
  }
  return kExitBadInput;
}
