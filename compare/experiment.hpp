// The Monte-Carlo comparison: every solver of an experiment on the same simulated recordings, scored with
// the same metrics, with each error's ratio to the Cramer-Rao bound. An experiment (bench/experiments/*.json,
// documented in bench/experiments/README.md) is a base scenario, a grid over scenario fields, and a list of
// solvers with their options. Trials run in parallel; the figures are the same bytes whatever the thread
// count, because every trial is seeded by its index and the reduction runs in trial order.
#pragma once

#include <cstddef>
#include <functional>
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

#include "magbench/compare/body_frame_trials.hpp"

namespace magbench {

struct ExperimentSolver {
  std::string label;   // the column name in the results: the method, or what the experiment calls it
  std::string method;  // a registered solver, or external:PATH (PATH resolved against the experiment's folder)
  std::vector<std::string> options;  // --opt key=value
};

struct Experiment {
  std::string name;
  std::string description;
  nlohmann::json base_scenario;  // a scenario document (simulate/scenarios/README.md)
  // Each grid axis: a dotted scenario path and its values; cells are the product, first axis slowest.
  std::vector<std::pair<std::string, std::vector<nlohmann::json>>> grid;
  std::vector<ExperimentSolver> solvers;
  int trials = 20;
  unsigned long long first_seed = 1;
  bool give_field = true;  // calibrate with the true field magnitude (--field)
  bool planar = false;     // 2-D calibration of the horizontal channels (--planar), against the planar truth
};

// Parses an experiment; `source` names it in errors, and relative scenario paths resolve against `base_dir`.
// Throws InputError naming the file and the problem.
Experiment experiment_from_json(const nlohmann::json& document, const std::string& source, const std::string& base_dir);

// An experiment's "solvers": "all" (the solvers that need no units) or a list of {"method", "options",
// "label"}, each method registered (an external:PATH relative to `base_dir`) and its options valid, labels
// unique. Throws InputError naming `source`.
std::vector<ExperimentSolver> experiment_solvers_from_json(const nlohmann::json& list, const std::string& source,
                                                           const std::string& base_dir);

// One (cell, solver) row of the results.
struct ComparisonRow {
  std::vector<std::pair<std::string, nlohmann::json>> cell;  // the grid values of the cell
  std::string solver;
  int trials = 0;
  int failures = 0;  // refused, failed or not converged
  double median_iterations = 0.0;
  // Over the trials that converged: RMS and 95th percentile of each error.
  double offset_rms = 0.0, offset_p95 = 0.0;        // raw units
  double shape_rms = 0.0, shape_p95 = 0.0;          // relative
  double magnitude_rms = 0.0, magnitude_p95 = 0.0;  // field units
  double heading_rms_deg = 0.0, heading_p95_deg = 0.0;
  // RMS error over the RMS Cramer-Rao bound of the same trials; 0 where no bound applies (no noise, planar).
  double offset_over_bound = 0.0, shape_over_bound = 0.0, magnitude_over_bound = 0.0;
  // Experiments with gross outliers (noise.outlier_fraction > 0 in some cell): the same RMS errors over the
  // RMS bound of each trial's inliers alone (all its samples in a trial without outliers); inlier_bound says
  // the experiment has them (and the outputs their columns). 0 where no bound applies.
  bool inlier_bound = false;
  double offset_over_inlier_bound = 0.0, shape_over_inlier_bound = 0.0, magnitude_over_inlier_bound = 0.0;
  // RMS over the trials of each fit's residual on its own samples (what a user sees without a truth; the
  // paper's "RMSE"): about the noise, whatever the calibration error.
  double residual_rms = 0.0;
  double median_time_s = 0.0;  // measured, so not part of the deterministic outputs
  // Scenarios with an `imu` section only: each converged fit aligned to the accelerometer and scored in the body
  // frame (compare/body_frame_trials.hpp); its columns follow the others.
  std::optional<BodyFrameFigures> body_frame;
  // The solver runs another program (runs_external_process, solvers/external.hpp): its time is that
  // process's wall time, start-up included; time.csv says so in its "timing" column.
  bool external_process = false;
};

// How far run_trials has got: reported after every trial it finishes.
struct TrialProgress {
  std::string experiment;    // the experiment's name
  std::size_t finished = 0;  // trials finished, of
  std::size_t total = 0;     // this shard's trials
  double elapsed_s = 0.0;    // wall time since the trials started
};

struct ComparisonOptions {
  int trials = 0;   // 0: the experiment's own
  int threads = 0;  // 0: every core
  int shard = 1;    // run only the trials t with t % shard_count == shard - 1
  int shard_count = 1;
  // Called from the worker threads after each trial, one call at a time; empty: nothing is reported. The
  // library prints nothing itself (`magbench compare` prints this on stderr: cli/commands.cpp).
  std::function<void(const TrialProgress&)> progress;
};

// The raw outcome of the trials (of one shard, or all): what the reduction to rows needs, and what shards
// exchange (its JSON form round-trips every double exactly).
struct TrialResults {
  std::string experiment, description;
  std::vector<std::vector<std::pair<std::string, nlohmann::json>>> cells;
  std::vector<std::string> solvers;  // labels
  int trials = 0;
  unsigned long long first_seed = 0;
  std::vector<nlohmann::json> items;  // per (cell, trial): null when another shard runs it
  // experiment_digest of what ran, and which shard of how many: merge combines one run's complete set.
  std::string digest;
  int shard = 1, shard_count = 1;
  std::vector<bool> external_process;  // per solver: runs_external_process (the timings' kind)
};

// 64-bit FNV-1a, as 16 hex digits, of the canonical JSON (keys sorted, doubles round-tripping) of the
// resolved experiment: base scenario, grid, solvers (label, method, options), field, planar, trials, seed.
std::string experiment_digest(const Experiment& experiment, int trials);

TrialResults run_trials(const Experiment& experiment, const ComparisonOptions& options);
// Every item present, from the shards of one experiment, each item from exactly one. Throws InputError.
TrialResults merge_trials(const std::vector<TrialResults>& shards, const std::vector<std::string>& sources);
std::vector<ComparisonRow> reduce_trials(const TrialResults& results);
std::vector<ComparisonRow> run_comparison(const Experiment& experiment, const ComparisonOptions& options);

nlohmann::json trials_to_json(const TrialResults& results);
TrialResults trials_from_json(const nlohmann::json& document, const std::string& source);

// The deterministic outputs (no timings) and the timing table, as text.
std::string comparison_csv(const std::vector<ComparisonRow>& rows);
nlohmann::json comparison_json(const std::string& name, const std::string& description,
                               const std::vector<ComparisonRow>& rows);
std::string comparison_markdown(const std::string& name, const std::string& description,
                                const std::vector<ComparisonRow>& rows);
std::string comparison_time_csv(const std::vector<ComparisonRow>& rows);

}  // namespace magbench
