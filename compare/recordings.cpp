// Parsing, reading and running a recordings experiment (compare/recordings.hpp, docs/recordings.md); the
// reduction and the outputs are in compare/recordings_report.cpp.
#include "magbench/compare/recordings.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <sstream>
#include <thread>

#include "magbench/alignment/estimator.hpp"
#include "magbench/io/csv.hpp"
#include "magbench/io/json_io.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/models/units.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench {
namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& source, const std::string& what) {
  throw InputError(fmt::format("{}: {}", source, what));
}

constexpr int kMaxFolds = 1000;

// "mx,my,mz" or ["mx", "my", "mz"]: names or 1-based numbers, as calibrate --columns.
std::vector<std::string> column_list(const json& value, const std::string& where, std::size_t count) {
  std::vector<std::string> columns;
  if (value.is_string()) {
    std::stringstream in(value.get<std::string>());
    for (std::string c; std::getline(in, c, ',');) columns.push_back(c);
  } else if (value.is_array()) {
    for (const json& c : value) {
      if (!c.is_string()) bad(where, fmt::format("expected column names, not {}", value.dump()));
      columns.push_back(c.get<std::string>());
    }
  } else {
    bad(where, fmt::format("expected a string like \"mx,my,mz\", not {}", value.dump()));
  }
  if (columns.size() != count || std::any_of(columns.begin(), columns.end(), [](const auto& c) { return c.empty(); })) {
    bad(where, fmt::format("expected {} column names or numbers from 1, found {}", count, value.dump()));
  }
  return columns;
}

// The keys a recording entry shares with a folder entry; returns false for a key it does not know.
bool read_common_key(RecordingSpec& spec, const std::string& key, const json& value, const std::string& where) {
  if (key == "columns") {
    // read by finish_spec, which knows "planar" (2 columns) whatever the keys' order
  } else if (key == "scale") {
    if (!value.is_number() || !(value.get<double>() > 0.0) || !std::isfinite(value.get<double>())) {
      bad(where, fmt::format("\"scale\": expected a positive number, found {}", value.dump()));
    }
    spec.scale = value.get<double>();
  } else if (key == "planar") {
    if (!value.is_boolean()) bad(where, fmt::format("\"planar\": expected true or false, found {}", value.dump()));
    spec.planar = value.get<bool>();
  } else if (key == "units") {
    if (!value.is_string())
      bad(where, fmt::format("\"units\": expected \"nT\", \"uT\", \"mG\" or \"G\", found {}", value.dump()));
    try {
      nanotesla_per_unit(value.get<std::string>());
    } catch (const std::exception& e) {
      bad(where, fmt::format("\"units\": {}", e.what()));
    }
    spec.units = value.get<std::string>();
  } else if (key == "field") {
    if (!value.is_number() || !(value.get<double>() > 0.0) || !std::isfinite(value.get<double>())) {
      bad(where,
          fmt::format("\"field\": expected a positive number (the field magnitude in the data's units), found {}",
                      value.dump()));
    }
    spec.field = value.get<double>();
  } else if (key == "accel") {
    if (value.is_boolean() && !value.get<bool>()) {
      spec.detect_accel = false;
    } else {
      spec.accel_columns = column_list(value, where + " \"accel\"", 3);
    }
  } else {
    return false;
  }
  return true;
}

// Columns of a 2-D recording are two; the accelerometer needs 3-D.
void finish_spec(RecordingSpec& spec, const json& entry, const std::string& where) {
  if (entry.contains("columns"))
    spec.columns = column_list(entry["columns"], where + " \"columns\"", spec.planar ? 2 : 3);
  if (spec.planar && !spec.accel_columns.empty())
    bad(where, "\"accel\": a planar recording has no dip (drop \"accel\" or \"planar\")");
  if (spec.planar) spec.detect_accel = false;
}

std::vector<RecordingSpec> parse_folder(const json& entry, const std::string& source, const std::string& base_dir) {
  const std::string where = fmt::format("{}: \"recordings\"", source);
  RecordingSpec common;
  std::string folder;
  for (const auto& [key, value] : entry.items()) {
    if (key == "folder" && value.is_string()) {
      folder = value.get<std::string>();
    } else if (!read_common_key(common, key, value, where)) {
      bad(where, fmt::format("unknown or malformed field \"{}\" (a folder takes folder, columns, scale, planar, units, "
                             "field, accel; see docs/recordings.md)",
                             key));
    }
  }
  if (folder.empty()) bad(where, "\"folder\": a folder name is required");
  finish_spec(common, entry, where);
  const std::filesystem::path dir = std::filesystem::path(base_dir) / folder;
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) bad(where, fmt::format("\"folder\": {}: not a folder", dir.string()));
  // The folder's *.csv files, sorted by name byte for byte: the same list on every machine.
  std::vector<std::string> names;
  for (const auto& file : std::filesystem::directory_iterator(dir)) {
    const std::string name = file.path().filename().string();
    if (file.is_regular_file() && name.size() > 4 && name.compare(name.size() - 4, 4, ".csv") == 0)
      names.push_back(name);
  }
  std::sort(names.begin(), names.end());
  if (names.empty()) bad(where, fmt::format("\"folder\": {}: no *.csv recordings in it", dir.string()));
  std::vector<RecordingSpec> specs;
  for (const std::string& name : names) {
    RecordingSpec spec = common;
    spec.path = (dir / name).string();
    spec.name = std::filesystem::path(name).stem().string();
    specs.push_back(spec);
  }
  return specs;
}

RecordingSpec parse_file(const json& entry, const std::string& where, const std::string& base_dir) {
  if (!entry.is_object()) bad(where, fmt::format("expected {{\"file\": ..., \"columns\": ...}}, not {}", entry.dump()));
  RecordingSpec spec;
  std::string file;
  for (const auto& [key, value] : entry.items()) {
    if (key == "file" && value.is_string()) {
      file = value.get<std::string>();
    } else if (key == "name" && value.is_string() && !value.get<std::string>().empty()) {
      spec.name = value.get<std::string>();
    } else if (!read_common_key(spec, key, value, where)) {
      bad(where, fmt::format("unknown or malformed field \"{}\" (a recording takes file, name, columns, scale, planar, "
                             "units, field, accel; see docs/recordings.md)",
                             key));
    }
  }
  if (file.empty()) bad(where, "\"file\": a file name is required");
  finish_spec(spec, entry, where);
  spec.path = (std::filesystem::path(base_dir) / file).string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(spec.path, ec))
    bad(where, fmt::format("\"file\": {}: no such file", spec.path));
  if (spec.name.empty()) spec.name = std::filesystem::path(file).stem().string();
  return spec;
}

std::vector<ExperimentSolver> parse_recording_solvers(const json& list, const std::vector<RecordingSpec>& recordings,
                                                      const std::string& source, const std::string& base_dir) {
  const bool every_unit =
      std::all_of(recordings.begin(), recordings.end(), [](const auto& r) { return !r.units.empty(); });
  if (list.is_string() && list.get<std::string>() == "all") {
    // "all": the firmware emulations too when every recording gives its units (they work in their own).
    std::vector<ExperimentSolver> solvers;
    for (const auto& s : registered_solvers()) {
      if (s->working_units() == nullptr || every_unit) solvers.push_back({s->name(), s->name(), {}});
    }
    return solvers;
  }
  std::vector<ExperimentSolver> solvers = experiment_solvers_from_json(list, source, base_dir);
  for (const auto& s : solvers) {
    const Solver& solver = find_solver(s.method);
    for (const auto& r : recordings) {
      if (solver.working_units() != nullptr && r.units.empty()) {
        bad(source, fmt::format("solver '{}' works in {} as its firmware does: recording '{}' needs \"units\"", s.label,
                                solver.working_units(), r.name));
      }
    }
  }
  return solvers;
}

bool is_number_name(const std::string& text) {
  return !text.empty() && std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// The accelerometer's columns when one of the first lines (64 KiB) names ax,ay,az or acc_x,acc_y,acc_z, as
// calibrate detects them (cli/imu_columns.cpp, read_calibration_recording).
std::vector<std::string> detect_accel_columns(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string text(64 * 1024, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<std::size_t>(in.gcount()));
  std::istringstream stream(text);
  const std::vector<std::vector<std::string>> candidates = {{"ax", "ay", "az"}, {"acc_x", "acc_y", "acc_z"}};
  for (std::string line; std::getline(stream, line);) {
    for (char& c : line) {
      if (c == ',' || c == '\t' || c == '\r') c = ' ';
    }
    std::istringstream fields(line);
    std::vector<std::string> names;
    for (std::string f; fields >> f;) names.push_back(f);
    for (const auto& candidate : candidates) {
      if (std::all_of(candidate.begin(), candidate.end(),
                      [&](const std::string& c) { return std::find(names.begin(), names.end(), c) != names.end(); })) {
        return candidate;
      }
    }
  }
  return {};
}

// 64-bit FNV-1a over bytes, continuing from `hash`.
std::uint64_t fnv1a(const void* data, std::size_t size, std::uint64_t hash = 14695981039346656037ULL) {
  const auto* bytes = static_cast<const unsigned char*>(data);
  for (std::size_t k = 0; k < size; ++k) hash = (hash ^ bytes[k]) * 1099511628211ULL;
  return hash;
}

template <int Dim>
Samples<Dim> columns_of(const Eigen::MatrixXd& values, const std::vector<Eigen::Index>& indices) {
  Samples<Dim> out(Dim, static_cast<Eigen::Index>(indices.size()));
  for (std::size_t k = 0; k < indices.size(); ++k) out.col(static_cast<Eigen::Index>(k)) = values.col(indices[k]);
  return out;
}

// One solver on one fold: fitted on the other folds, scored on this one.
template <int Dim>
json run_fold(const Solver& solver, const ExperimentSolver& spec, const RecordingSpec& recording,
              const LoadedRecording& data, int folds, int fold) {
  const Eigen::Index n = data.magnetometer.cols();
  const auto train = fold_indices(n, folds, fold, false), held = fold_indices(n, folds, fold, true);
  const Samples<Dim> train_mag = columns_of<Dim>(data.magnetometer, train),
                     held_mag = columns_of<Dim>(data.magnetometer, held);
  SolverOptions options;
  options.field_norm = recording.field;
  options.data_units = recording.units;
  options.method_options = spec.options;
  options.canonical_form.reset();  // W as solved: scored by magnitudes and an alignment that starts from it
  const SolverSummary<Dim> s = solver.solve(train_mag, options);
  json record = {{"converged", false},
                 {"iterations", s.iterations},
                 {"time_s", s.wall_time_s},
                 {"spread", nullptr},
                 {"dip", nullptr}};
  if (!s.converged() || !calibration_problem(s.calibration).empty()) return record;
  const double spread = heldout_magnitude_spread<Dim>(s.calibration, held_mag);
  if (!std::isfinite(spread)) return record;
  record["converged"] = true;
  record["spread"] = spread;
  if constexpr (Dim == 3) {
    if (data.accelerometer.rows() == 3) {
      // The rotation a magnitude-only fit leaves free, found on the training folds in closed form
      // (docs/alignment.md section 2): the refinement would re-fit W and the offset jointly and so score the
      // alignment's own fit, the same whatever the solver.
      AlignmentOptions alignment;
      alignment.refine = false;
      const AlignmentSummary aligned = align_to_accelerometer(
          s.calibration, train_mag, columns_of<3>(data.accelerometer, train), nullptr, alignment);
      if (aligned.ok) {
        const double dip =
            heldout_dip_spread_deg(aligned.calibration, held_mag, columns_of<3>(data.accelerometer, held));
        if (std::isfinite(dip)) record["dip"] = dip;
      }
    }
  }
  return record;
}

}  // namespace

bool is_recordings_experiment(const json& document) { return document.is_object() && document.contains("recordings"); }

RecordingsExperiment recordings_experiment_from_json(const json& doc, const std::string& source,
                                                     const std::string& base_dir) {
  if (!doc.is_object()) bad(source, "expected an experiment object (docs/recordings.md)");
  RecordingsExperiment e;
  e.source = source;
  e.name = std::filesystem::path(source).stem().string();
  const json* solvers = nullptr;
  for (const auto& [key, value] : doc.items()) {
    if (key == "description" && value.is_string()) {
      e.description = value.get<std::string>();
    } else if (key == "recordings" && value.is_object()) {
      e.recordings = parse_folder(value, source, base_dir);
    } else if (key == "recordings" && value.is_array() && !value.empty()) {
      for (std::size_t k = 0; k < value.size(); ++k) {
        e.recordings.push_back(parse_file(value[k], fmt::format("{}: \"recordings\"[{}]", source, k), base_dir));
      }
    } else if (key == "solvers") {
      solvers = &value;
    } else if (key == "folds") {
      if (!is_whole_number(value) || value.get<std::uint64_t>() < 2 || value.get<std::uint64_t>() > kMaxFolds) {
        bad(source, fmt::format("\"folds\": expected a whole number in 2 .. {}, found {}", kMaxFolds, value.dump()));
      }
      e.folds = value.get<int>();
    } else {
      bad(source,
          fmt::format("unknown or malformed field \"{}\" (a recordings experiment takes description, recordings "
                      "(a non-empty list or a folder), solvers, folds; see docs/recordings.md)",
                      key));
    }
  }
  if (e.recordings.empty()) bad(source, "\"recordings\" is required");
  if (solvers == nullptr) bad(source, "\"solvers\" is required");
  for (std::size_t a = 0; a < e.recordings.size(); ++a) {
    const std::string& name = e.recordings[a].name;
    if (name.find_first_of(",\"\n|") != std::string::npos)
      bad(source, fmt::format("recording name '{}': no commas, quotes or bars", name));
    for (std::size_t b = 0; b < a; ++b) {
      if (e.recordings[b].name == name) {
        bad(source, fmt::format("two recordings are named '{}' ({} and {}): give each a \"name\"", name,
                                e.recordings[b].path, e.recordings[a].path));
      }
    }
  }
  e.solvers = parse_recording_solvers(*solvers, e.recordings, source, base_dir);
  return e;
}

LoadedRecording load_recording(const RecordingSpec& spec) {
  const int dim = spec.planar ? 2 : 3;
  const std::vector<std::string> plain = {"x", "y", "z"}, prefixed = {"mx", "my", "mz"};
  ReadOptions options;
  options.collapse_repeats = true;  // calibrate's default: a row equal to the one before counts once
  if (spec.columns.empty()) {
    options.columns.assign(plain.begin(), plain.begin() + dim);
    options.alternative_columns.assign(prefixed.begin(), prefixed.begin() + dim);
  } else {
    options.columns = spec.columns;
  }
  LoadedRecording out;
  const bool named = spec.columns.empty() || !is_number_name(spec.columns.front());
  out.accel_columns = spec.accel_columns;
  if (out.accel_columns.empty() && spec.detect_accel && named) out.accel_columns = detect_accel_columns(spec.path);
  // One read of every column, so that the rows stay together and repeats are judged on all of them.
  for (const auto& c : out.accel_columns) {
    options.columns.push_back(c);
    if (!options.alternative_columns.empty()) options.alternative_columns.push_back(c);
  }
  const SampleTable table = read_samples(spec.path, options);
  out.magnetometer = table.values.topRows(dim) * spec.scale;
  if (!out.accel_columns.empty()) out.accelerometer = table.values.bottomRows(3);
  return out;
}

template <int Dim>
double heldout_magnitude_spread(const Calibration<Dim>& calibration, const Samples<Dim>& held_out) {
  std::vector<double> magnitudes;
  const Samples<Dim> corrected = calibration.apply(held_out);
  double mean = 0.0;
  for (Eigen::Index k = 0; k < corrected.cols(); ++k) {
    magnitudes.push_back(corrected.col(k).norm());
    mean += magnitudes.back();
  }
  mean /= static_cast<double>(magnitudes.size());
  return standard_deviation(magnitudes) / mean;
}
template double heldout_magnitude_spread<2>(const Calibration<2>&, const Samples<2>&);
template double heldout_magnitude_spread<3>(const Calibration<3>&, const Samples<3>&);

double heldout_dip_spread_deg(const Calibration<3>& calibration, const Samples<3>& magnetometer,
                              const Samples<3>& accelerometer) {
  // As the alignment, only samples at rest: |a| within its tolerance (5 %) of the median |a| of the fold.
  std::vector<double> norms;
  for (Eigen::Index k = 0; k < accelerometer.cols(); ++k) norms.push_back(accelerometer.col(k).norm());
  const double median = median_high(norms);
  std::vector<Eigen::Index> still;
  for (Eigen::Index k = 0; k < accelerometer.cols(); ++k) {
    if (std::abs(norms[static_cast<std::size_t>(k)] - median) <= AlignmentOptions{}.accel_tolerance * median)
      still.push_back(k);
  }
  if (still.size() < 2) return std::numeric_limits<double>::quiet_NaN();
  return standard_deviation(
      gravity_field_angles_deg(calibration, columns_of<3>(magnetometer, still), columns_of<3>(accelerometer, still)));
}

std::vector<Eigen::Index> fold_indices(Eigen::Index samples, int folds, int fold, bool held_out) {
  std::vector<Eigen::Index> indices;
  for (Eigen::Index i = 0; i < samples; ++i) {
    if ((i % folds == fold) == held_out) indices.push_back(i);
  }
  return indices;
}

RecordingTrials run_recording_trials(const RecordingsExperiment& e, const ComparisonOptions& options) {
  RecordingTrials out;
  out.experiment = e.name;
  out.description = e.description;
  out.folds = e.folds;
  out.shard = options.shard;
  out.shard_count = options.shard_count;
  for (const auto& s : e.solvers) out.solvers.push_back(s.label);
  // Every recording read before any fit: a bad file is refused before work. The digest covers what was read.
  std::vector<LoadedRecording> data;
  json settings = json::array();
  std::uint64_t hash = 14695981039346656037ULL;
  for (const auto& r : e.recordings) {
    try {
      data.push_back(load_recording(r));
    } catch (const InputError& error) {
      throw InputError(fmt::format("{}: recording '{}': {}", e.source, r.name, error.what()));
    }
    const LoadedRecording& d = data.back();
    if (d.magnetometer.cols() < 2 * static_cast<Eigen::Index>(e.folds)) {
      throw InputError(fmt::format("{}: recording '{}': {}: {} distinct rows, fewer than 2 per fold (\"folds\": {})",
                                   e.source, r.name, r.path, d.magnetometer.cols(), e.folds));
    }
    out.recordings.push_back(r.name);
    out.has_accel.push_back(d.accelerometer.rows() == 3);
    settings.push_back(
        {r.name, r.columns, r.scale, r.planar, r.units, r.field ? json(*r.field) : json(), d.accel_columns});
    hash = fnv1a(d.magnetometer.data(), sizeof(double) * static_cast<std::size_t>(d.magnetometer.size()), hash);
    hash = fnv1a(d.accelerometer.data(), sizeof(double) * static_cast<std::size_t>(d.accelerometer.size()), hash);
  }
  json solvers = json::array();
  for (const auto& s : e.solvers) solvers.push_back({s.label, s.method, s.options});
  const std::string canonical = json{{"recordings", settings}, {"solvers", solvers}, {"folds", e.folds}}.dump();
  out.digest = fmt::format("{:016x}", fnv1a(canonical.data(), canonical.size(), hash));

  std::vector<const Solver*> registered;
  for (const auto& s : e.solvers) registered.push_back(&find_solver(s.method));
  const std::size_t items = e.recordings.size() * static_cast<std::size_t>(e.folds);
  out.items.assign(items, json());
  std::vector<std::size_t> mine;
  for (std::size_t i = 0; i < items; ++i) {
    if (static_cast<int>(i % static_cast<std::size_t>(options.shard_count)) == options.shard - 1) mine.push_back(i);
  }
  const auto run_item = [&](std::size_t item) {
    const std::size_t r = item / static_cast<std::size_t>(e.folds);
    const int fold = static_cast<int>(item % static_cast<std::size_t>(e.folds));
    const RecordingSpec& spec = e.recordings[r];
    json records = json::array();
    for (std::size_t s = 0; s < registered.size(); ++s) {
      const Solver& solver = *registered[s];
      if (spec.planar ? !solver.supports_planar() : !solver.supports_spatial()) {
        records.push_back(nullptr);  // not applicable: no row
      } else if (spec.planar) {
        records.push_back(run_fold<2>(solver, e.solvers[s], spec, data[r], e.folds, fold));
      } else {
        records.push_back(run_fold<3>(solver, e.solvers[s], spec, data[r], e.folds, fold));
      }
    }
    out.items[item] = {{"solvers", records}};
  };
  // A pool over this shard's items; every result lands in its own slot, so the thread count changes nothing.
  const int threads =
      std::max(1, options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency()));
  std::atomic<std::size_t> next{0};
  std::mutex mutex;
  std::exception_ptr failure;
  const auto worker = [&] {
    for (std::size_t k; (k = next.fetch_add(1)) < mine.size();) {
      try {
        run_item(mine[k]);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(mutex);
        if (!failure) failure = std::current_exception();
        next = mine.size();
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  return out;
}

}  // namespace magbench
