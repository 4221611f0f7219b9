// The user's own recordings as the benchmark (docs/recordings.md): every solver of an experiment on every
// recording of a folder or list, scored without a truth by k-fold interleaved cross-validation: fit on the
// other folds, then the spread (std / mean) of the corrected magnitude |W (y - o)| on the held-out fold, and,
// where the recording has an accelerometer, the held-out spread of the angle between gravity and the field
// (the dip). Work items are (recording, fold) pairs, run in parallel into their own slots and reduced in
// order, so the outputs are the same bytes whatever the thread count; shards exchange the items as JSON.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "magbench/compare/experiment.hpp"
#include "magbench/models/calibration.hpp"

namespace magbench {

// One recording as the experiment names it, and how to read it (the options of `magbench calibrate`).
struct RecordingSpec {
  std::string name;                  // in the results: "name", or the file's name without its extension
  std::string path;                  // resolved against the experiment file's folder
  std::vector<std::string> columns;  // empty: x,y,z (or mx,my,mz), as calibrate's default
  double scale = 1.0;                // multiplies the magnetometer's values
  bool planar = false;               // 2-D: the horizontal channels, the planar solvers
  std::string units;                 // "nT" .. "G" or "": lets the firmware emulations run
  std::optional<double> field;       // the field magnitude in the data's units, as calibrate --field
  // The accelerometer's columns: given, or found in the header (ax,ay,az / acc_x,acc_y,acc_z) unless
  // "accel": false; none for a planar recording.
  std::vector<std::string> accel_columns;
  bool detect_accel = true;
};

struct RecordingsExperiment {
  std::string source;  // the experiment file, for messages
  std::string name;
  std::string description;
  std::vector<RecordingSpec> recordings;
  std::vector<ExperimentSolver> solvers;
  int folds = 5;
};

// True for an experiment document with "recordings" (instead of "scenario").
bool is_recordings_experiment(const nlohmann::json& document);

// Parses a recordings experiment; relative paths resolve against `base_dir`, a folder's recordings are its
// *.csv files in byte order of their names. Throws InputError naming `source`, the key and the file.
RecordingsExperiment recordings_experiment_from_json(const nlohmann::json& document, const std::string& source,
                                                     const std::string& base_dir);

// A recording as read: the magnetometer (scaled, repeated rows collapsed over every column read) and the
// accelerometer's rows beside it (0 rows without one).
struct LoadedRecording {
  Eigen::MatrixXd magnetometer;   // 2 or 3 rows, one column per sample
  Eigen::MatrixXd accelerometer;  // 3 rows or none
  std::vector<std::string> accel_columns;
};

// Reads a recording the way calibrate does (io/csv.hpp, same defaults). Throws InputError naming the file.
LoadedRecording load_recording(const RecordingSpec& spec);

// The held-out scores of one fit (docs/recordings.md): the corrected magnitude's spread std/mean (population
// standard deviation) over `held_out`, and the standard deviation (degrees) of the gravity-field angle over
// its samples whose accelerometer magnitude is within 5 % of their median.
template <int Dim>
double heldout_magnitude_spread(const Calibration<Dim>& calibration, const Samples<Dim>& held_out);
double heldout_dip_spread_deg(const Calibration<3>& calibration, const Samples<3>& magnetometer,
                              const Samples<3>& accelerometer);

// The sample indices of fold `fold` of `folds`: i with i % folds == fold (0-based), and the rest.
std::vector<Eigen::Index> fold_indices(Eigen::Index samples, int folds, int fold, bool held_out);

// The raw outcome of the (recording, fold) items, as compare --shard writes it.
struct RecordingTrials {
  std::string experiment, description;
  std::vector<std::string> recordings;  // names
  std::vector<bool> has_accel;          // per recording
  std::vector<std::string> solvers;     // labels
  int folds = 0;
  std::vector<nlohmann::json> items;  // per (recording, fold), recording slowest; null: another shard's
  std::string digest;                 // of the experiment and the data read
  int shard = 1, shard_count = 1;
};

RecordingTrials run_recording_trials(const RecordingsExperiment& experiment, const ComparisonOptions& options);
nlohmann::json recording_trials_to_json(const RecordingTrials& trials);
RecordingTrials recording_trials_from_json(const nlohmann::json& document, const std::string& source);
bool is_recording_trials(const nlohmann::json& document);
RecordingTrials merge_recording_trials(const std::vector<RecordingTrials>& shards,
                                       const std::vector<std::string>& sources);

// One (recording, solver) row of the results.
struct RecordingRow {
  std::string recording, solver;
  int folds = 0;
  int failures = 0;                      // folds where the solver refused, failed or did not converge
  double heldout_spread = 0.0;           // mean over the folds that converged
  std::optional<double> dip_spread_deg;  // mean over the folds aligned; none without an accelerometer
  double median_iterations = 0.0;
  double rank = 0.0;           // on this recording, 1 = best; ties share the mean rank
  double ratio_to_best = 0.0;  // heldout_spread over the best on this recording; 0 when failing
  double median_time_s = 0.0;  // measured: time.csv only
};

std::vector<RecordingRow> reduce_recording_trials(const RecordingTrials& trials);

// results.csv, results.json, SUMMARY.md (deterministic) and time.csv.
std::string recordings_csv(const std::vector<RecordingRow>& rows);
nlohmann::json recordings_json(const RecordingTrials& trials, const std::vector<RecordingRow>& rows);
std::string recordings_markdown(const RecordingTrials& trials, const std::vector<RecordingRow>& rows);
std::string recordings_time_csv(const std::vector<RecordingRow>& rows);

}  // namespace magbench
