// The subcommands of the `magbench` program. Each returns the process exit code:
// 0 success, 1 a solver that failed or did not converge, 2 bad input (a message on stderr), 3 the
// regression gate (`check`) failed, 4 an internal error (any other exception: a bug or no memory).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "magbench/io/csv.hpp"
#include "magbench/models/wmm.hpp"
#include "magbench/quality/planarity.hpp"

namespace magbench::cli {

inline constexpr int kExitSolverFailed = 1;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitGateFailed = 3;
inline constexpr int kExitInternalError = 4;

struct SimulateArgs {
  std::string scenario_path;
  std::optional<unsigned long long> seed;
  std::optional<int> samples;
  std::vector<std::string> overrides;  // --set path=value
  std::string output_path;             // -o; stdout when empty
  std::string truth_path;              // --truth; not written when empty
};

// --site LAT,LON[,ALT_M] [--date YYYY-MM-DD] [--model NAME]: a place and date for the World Magnetic Model
// (cli/field_command.cpp), as typed.
struct SiteArgs {
  std::string site;   // empty: no --site
  std::string date;   // empty: today (UTC)
  std::string model;  // empty: the shipped model covering the date
};

// The model's field at a resolved site and date.
struct SiteField {
  GeodeticSite site;
  CalendarDate date;
  double decimal_year = 0.0;
  std::string model;  // "WMM2025"
  GeomagneticField field;
};

// The reference field of a recording, from --field or from --site with --units: its magnitude in the
// data's units (the horizontal intensity for a planar recording, which a level turn sees) and, from --site,
// the model's field there (the inclination for the alignment's start and the heading metric).
struct ReferenceField {
  std::optional<double> magnitude;  // data units; nothing when neither --field nor --site is given
  std::optional<SiteField> site;    // with --site
  std::string units;                // with --site: the data's units the magnitude is in
  std::string source() const;       // "--field", "WMM2025 at 45, 10, 0 m on 2026-01-01 (in uT)", "" without
};

// Resolves --site/--date/--model; nothing when no --site. Throws InputError naming the option.
std::optional<SiteField> resolve_site(const SiteArgs& args);
// --field or --site (which needs --units and excludes --field); throws InputError.
ReferenceField reference_field(const std::optional<double>& field, const SiteArgs& site, const std::string& units,
                               bool planar);
// The JSON of a site's field: model, date, decimal_year, site, north_nT ... declination_deg, declination_zone.
nlohmann::json site_field_to_json(const SiteField& site_field);

struct FieldArgs {
  SiteArgs site;
  bool json = false;
  std::string output_path;  // -o; stdout when empty
};

// A recording to read: the file and how to read it (shared by calibrate, inspect, recommend and apply).
struct RecordingArgs {
  std::string input_path;
  std::vector<std::string> columns;  // names or 1-based numbers; default x,y,z (or mx,my,mz)
  double scale = 1.0;                // multiplies every value
  bool keep_repeats = false;         // keep rows equal to the row before (default: collapse them)
};

struct CalibrateArgs {
  RecordingArgs recording;
  std::string method;
  std::optional<double> field;
  SiteArgs site;  // --site instead of --field (with --units)
  std::optional<std::string> fit;
  bool planar = false;
  std::vector<std::string> options;  // --opt key=value
  std::string canonical = "symmetric";
  std::string output_path;  // -o; stdout when empty
  bool timing = false;
  std::string emit = "json";  // --emit: json, c, ardupilot, px4, matlab, magneto, motioncal
  bool gates = false;         // --gates: firmware acceptance checks (table on stderr, "gates" in the JSON)
  std::string units;          // --units nT|uT|mG|G: the data's units (recorded; the gates' limits, firmware exports)
  bool quiet = false;         // --quiet: no human summary on stderr
  std::string plot_prefix;    // --plot PREFIX: PREFIX.csv, PREFIX.png, PREFIX.svg of the calibration written
  // The IMU (docs/alignment.md): with accelerometer columns (given, or ax,ay,az / acc_x,acc_y,acc_z found in
  // the header) W is aligned to the accelerometer frame.
  std::vector<std::string> accel_columns;  // --accel: 3 names or 1-based numbers
  std::vector<std::string> gyro_columns;   // --gyro
  std::string time_column;                 // --time
  std::string gyro_units = "rad/s";        // --gyro-units rad/s|deg/s
  bool no_accel = false;                   // --no-accel: do not auto-detect accelerometer columns
  bool gyro_constraint = false;            // --gyro-constraint: the constant-field constraint (needs --gyro, --time)
  // --threads K: threads of the moment pass (SolverOptions::threads); unset: the machine's cores from
  // kThreadedSamples samples on, else 1. The output does not depend on it.
  std::optional<int> threads;
};
inline constexpr long long kThreadedSamples = 100000;

struct ApplyArgs {
  std::string calibration_path;  // any --emit format, detected from its content; "-" standard input
  RecordingArgs recording;
  std::string output_path;   // -o; stdout when empty
  std::string units;         // --units: the recording's units, when the calibration does not record them
  bool scale_given = false;  // --scale was given (else the calibration's recorded input scale applies)
};

struct EvaluateArgs {
  std::string calibration_path;
  std::string truth_path;
  std::optional<double> noise_sigma;  // raw units; adds the Cramer-Rao bounds
  std::string output_path;
};

struct CompareArgs {
  std::string experiment_path;
  int trials = 0;          // 0: the experiment's
  int threads = 0;         // 0: every core
  std::string output_dir;  // -o; the Markdown summary on stdout when empty
  std::string shard;       // "i/n": run that slice of the trials and write trials.json only
};

struct MergeArgs {
  std::vector<std::string> shard_dirs;
  std::string output_dir;
};

struct CheckArgs {
  std::string baseline_path;
  bool update = false;  // rewrite the baseline from the current code instead of checking
};

struct InspectArgs {
  RecordingArgs recording;
  bool planar = false;
  std::optional<double> field;
  SiteArgs site;            // --site instead of --field (with --units)
  std::string units;        // --units: the data's units, for --site
  bool json = false;        // --json: the report as JSON instead of text
  std::string output_path;  // -o; stdout when empty
  std::string plot_prefix;  // --plot PREFIX: PREFIX.csv, PREFIX.png, PREFIX.svg
  bool mcu = false;         // --mcu: also inspect the buffer a microcontroller keeps (solvers/buffer.hpp)
};

struct RecommendArgs {
  RecordingArgs recording;
  std::optional<double> field;
  SiteArgs site;                    // --site instead of --field (with --units)
  std::optional<double> budget_us;  // --budget-us: time per calibration a product can afford
  int trials = 20;                  // simulated recordings per solver
  bool planar = false;              // --planar: 2-D recording (columns x,y), the planar solvers
  bool mcu = false;                 // --mcu: rank under the MCU constraints (mcu_constraint_options)
  bool json = false;
  std::string output_path;
  std::string units;              // --units: the data's, for --site; ranks the firmware emulations too
  std::string firmware;           // --firmware: the emulation to compare with the recommendation
  std::vector<std::string> also;  // --also: methods ranked besides the registered ones (external:PATH)
};

// magbench track (cli/track_command.cpp, docs/online.md): the calibration after every `every` samples.
struct TrackArgs {
  RecordingArgs recording;
  std::string method = "als";
  std::optional<double> field;
  std::optional<std::string> fit;
  bool planar = false;
  std::vector<std::string> options;  // --opt key=value
  std::optional<double> half_life;   // --half-life, samples; none: no forgetting (the batch answer at the end)
  int every = 100;                   // --every: samples between rows
  std::string drift = "none";        // --drift none|ramp: the ramp Kalman filter on the offset
  std::string output_path;           // -o; stdout when empty
};

int run_simulate(const SimulateArgs& args);
int run_track(const TrackArgs& args);
int run_field(const FieldArgs& args);
int run_recommend(const RecommendArgs& args);
int run_inspect(const InspectArgs& args);
int run_check(const CheckArgs& args);
int run_compare(const CompareArgs& args);
int run_merge(const MergeArgs& args);
int run_calibrate(const CalibrateArgs& args);
int run_evaluate(const EvaluateArgs& args);
int run_methods(bool verbose);
int run_apply(const ApplyArgs& args);

// The recording's columns for `dim` axes (default names x,y[,z], else mx,my[,mz]); the path "-" reads
// standard input. `keep_other_fields`: every row and the text of every other field (for apply). Throws
// InputError.
SampleTable read_recording(const RecordingArgs& args, int dim, bool keep_other_fields = false);

// For a --planar recording: the not-planar finding from its x, y and z columns; nothing when they are
// level, or there is no z to judge by (--columns names two, or standard input, which is read once).
std::optional<Finding> planarity_finding(const RecordingArgs& args);

// Writes text to a file atomically, or to stdout when path is empty.
void emit(const std::string& path, const std::string& text);

}  // namespace magbench::cli
