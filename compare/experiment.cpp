#include "magbench/compare/experiment.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include "magbench/io/json_io.hpp"
#include "magbench/models/cramer_rao.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/external.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench {
namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& source, const std::string& what) {
  throw InputError(fmt::format("{}: {}", source, what));
}

constexpr std::uint64_t kMaxTrials = std::numeric_limits<int>::max();

// Trial t runs with seed first + t: the last one must still be a seed (scenario.hpp's range).
void check_seeds(unsigned long long first_seed, int trials, const std::string& source) {
  if (first_seed > kLargestSeed - static_cast<std::uint64_t>(trials - 1)) {
    bad(source, fmt::format("\"seed\" {} + {} trials passes the largest seed, {}: give a smaller seed", first_seed,
                            trials, kLargestSeed));
  }
}

// The result slots of a run, estimated from nlohmann's node sizes (about 400 bytes per (cell, trial) and
// 200 more per solver), refused before any work when the machine's memory cannot hold them.
void check_result_memory(std::size_t cells, int trials, std::size_t solvers, const std::string& name) {
  const double items = static_cast<double>(cells) * trials;
  const double bytes = items * (400.0 + 200.0 * static_cast<double>(solvers));
  const double physical =
      static_cast<double>(::sysconf(_SC_PHYS_PAGES)) * static_cast<double>(::sysconf(_SC_PAGE_SIZE));
  if (bytes > physical || items > static_cast<double>(std::numeric_limits<std::ptrdiff_t>::max() / 64)) {
    throw InputError(
        fmt::format("{}: {} cells x {} trials x {} solvers need about {:.3g} GB for their results, more than "
                    "this machine's {:.3g} GB: use fewer trials, or --shard i/n over several runs",
                    name, cells, trials, solvers, bytes / 1e9, physical / 1e9));
  }
}

std::vector<ExperimentSolver> parse_solvers(const json& list, const std::string& source, const std::string& base_dir) {
  std::vector<ExperimentSolver> solvers;
  if (list.is_string() && list.get<std::string>() == "all") {
    // "all": the solvers that work in any units; a firmware emulation needs the data's units and is named.
    for (const auto& s : registered_solvers()) {
      if (s->working_units() == nullptr) solvers.push_back({s->name(), s->name(), {}});
    }
    return solvers;
  }
  if (!list.is_array() || list.empty())
    bad(source, "\"solvers\": expected \"all\" or a non-empty array of {\"method\", \"options\", \"label\"}");
  for (const json& entry : list) {
    if (!entry.is_object() || !entry.contains("method") || !entry["method"].is_string()) {
      bad(source, fmt::format("\"solvers\": each entry needs a \"method\" string, not {}", entry.dump()));
    }
    ExperimentSolver s;
    const std::string written = entry["method"].get<std::string>();
    s.method = resolve_external_method(written, base_dir);  // external:PATH relative to the experiment's file
    const Solver& solver = [&]() -> const Solver& {
      try {
        return find_solver(s.method);  // throws, naming the registered methods
      } catch (const InputError& e) {
        bad(source, e.what());
      }
    }();
    for (const auto& [key, value] : entry.items()) {
      if (key == "method") continue;
      if (key == "options" && value.is_array()) {
        for (const json& o : value) {
          if (!o.is_string()) bad(source, fmt::format("solver '{}': options are \"key=value\" strings", s.method));
          s.options.push_back(o.get<std::string>());
        }
      } else if (key == "label" && value.is_string()) {
        s.label = value.get<std::string>();
      } else {
        bad(source, fmt::format("solver '{}': unknown or malformed field \"{}\" (expected method, options, label)",
                                s.method, key));
      }
    }
    OptionValues::parse(solver.accepted_option_specs(), s.options, s.method);  // refuse bad options before any trial
    if (s.label.empty())
      s.label = s.options.empty() ? written : fmt::format("{} {}", written, fmt::join(s.options, " "));
    if (s.label.find_first_of(",\"\n") != std::string::npos)
      bad(source, fmt::format("label '{}': no commas or quotes", s.label));
    for (const auto& other : solvers) {
      if (other.label == s.label) {
        bad(source, fmt::format("\"solvers\": the label '{}' is given twice: the result columns would be ambiguous "
                                "(give each entry its own \"label\")",
                                s.label));
      }
    }
    solvers.push_back(std::move(s));
  }
  return solvers;
}

// The scenario of one cell, with the trial's seed.
json cell_scenario(const Experiment& e, const std::vector<std::pair<std::string, json>>& cell,
                   unsigned long long seed) {
  json doc = e.base_scenario;
  for (const auto& [path, value] : cell) apply_override(doc, fmt::format("{}={}", path, value.dump()));
  apply_override(doc, fmt::format("seed={}", seed));
  return doc;
}

struct TrialRecord {
  bool converged = false;
  int iterations = 0;
  ErrorMetrics metrics;
  double time_s = 0.0;
  double residual_rms = 0.0;            // RMS of |corrected| - field over the samples the solver was given
  std::optional<BodyFrameRecord> body;  // IMU scenarios only (aligned stays false when the fit did not converge)
};

struct TrialBound {
  bool valid = false;
  double offset_sq = 0.0, shape_sq = 0.0, magnitude_sq = 0.0;
};

template <int Dim>
TrialRecord run_solver(const Solver& solver, const ExperimentSolver& spec, const Samples<Dim>& samples,
                       const Truth& truth, double field, const std::string& units, const Recording* imu = nullptr) {
  SolverOptions options;
  if (field > 0.0) options.field_norm = field;
  options.data_units = units;  // the scenario's: a firmware emulation works in its own units (Solver::working_units)
  options.method_options = spec.options;
  options.canonical_form.reset();  // W as solved: scored by what W^T W and the offset determine
  const SolverSummary<Dim> s = solver.solve(samples, options);
  TrialRecord r;
  r.time_s = s.wall_time_s;
  r.iterations = s.iterations;
  if (imu != nullptr) r.body = BodyFrameRecord{};
  if (!s.converged()) return r;
  r.residual_rms = s.calibration.residual_rms(samples);
  try {
    r.metrics = evaluate_calibration<Dim>(s.calibration, truth);
    r.converged = true;
  } catch (const std::invalid_argument&) {
    r.converged = false;
  }
  if constexpr (Dim == 3) {
    if (imu != nullptr && r.converged) {
      try {
        r.body = score_body_frame(s.calibration, *imu);
      } catch (const std::invalid_argument&) {
        r.body = BodyFrameRecord{};  // a singular fit: counted as an alignment failure
      }
    }
  }
  return r;
}

double rms(const std::vector<double>& values) {
  double sum = 0.0;
  for (const double v : values) sum += v * v;
  return values.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(values.size()));
}

std::string number(double value) { return fmt::format("{:.6g}", value); }

}  // namespace

std::vector<ExperimentSolver> experiment_solvers_from_json(const json& list, const std::string& source,
                                                           const std::string& base_dir) {
  return parse_solvers(list, source, base_dir);
}

Experiment experiment_from_json(const json& doc, const std::string& source, const std::string& base_dir) {
  if (!doc.is_object()) bad(source, "expected an experiment object (bench/experiments/README.md)");
  Experiment e;
  e.name = std::filesystem::path(source).stem().string();
  for (const auto& [key, value] : doc.items()) {
    if (key == "description" && value.is_string()) {
      e.description = value.get<std::string>();
    } else if (key == "scenario" && value.is_string()) {
      const std::filesystem::path path = std::filesystem::path(base_dir) / value.get<std::string>();
      e.base_scenario = read_json_file(path.string());
    } else if (key == "scenario" && value.is_object()) {
      e.base_scenario = value;
    } else if (key == "grid" && value.is_array()) {
      for (const json& axis : value) {
        if (!axis.is_object() || !axis.contains("path") || !axis["path"].is_string() || !axis.contains("values") ||
            !axis["values"].is_array() || axis["values"].empty() || axis.size() != 2) {
          bad(source, fmt::format("\"grid\": each axis is {{\"path\": \"noise.sigma\", \"values\": [...]}}, not {}",
                                  axis.dump()));
        }
        e.grid.emplace_back(axis["path"].get<std::string>(), axis["values"].get<std::vector<json>>());
      }
    } else if (key == "solvers") {
      e.solvers = parse_solvers(value, source, base_dir);
    } else if (key == "trials") {
      if (!is_whole_number(value) || value.get<std::uint64_t>() < 1 || value.get<std::uint64_t>() > kMaxTrials) {
        bad(source, fmt::format("\"trials\": expected a whole number in 1 .. {}, found {}", kMaxTrials, value.dump()));
      }
      e.trials = value.get<int>();
    } else if (key == "seed") {
      if (!is_whole_number(value) || value.get<std::uint64_t>() > kLargestSeed) {
        bad(source, fmt::format("\"seed\": expected a whole number in 0 .. {}, found {}", kLargestSeed, value.dump()));
      }
      e.first_seed = value.get<unsigned long long>();
    } else if (key == "field" && value.is_boolean()) {
      e.give_field = value.get<bool>();
    } else if (key == "planar" && value.is_boolean()) {
      e.planar = value.get<bool>();
    } else {
      bad(source,
          fmt::format("unknown or malformed field \"{}\" (expected description, scenario, grid, solvers, trials, "
                      "seed, field, planar; see bench/experiments/README.md)",
                      key));
    }
  }
  if (!e.base_scenario.is_object()) bad(source, "\"scenario\": a scenario file name or object is required");
  if (e.solvers.empty()) bad(source, "\"solvers\" is required");
  check_seeds(e.first_seed, e.trials, source);
  // Every cell's scenario must parse before any trial runs.
  std::vector<std::size_t> index(e.grid.size(), 0);
  while (true) {
    std::vector<std::pair<std::string, json>> cell;
    for (std::size_t a = 0; a < e.grid.size(); ++a) cell.emplace_back(e.grid[a].first, e.grid[a].second[index[a]]);
    scenario_from_json(cell_scenario(e, cell, e.first_seed), source);
    std::size_t a = e.grid.size();
    while (a > 0 && ++index[a - 1] == e.grid[a - 1].second.size()) index[--a] = 0;
    if (a == 0) break;
  }
  return e;
}

std::string experiment_digest(const Experiment& e, int trials) {
  json grid = json::array(), solvers = json::array();
  for (const auto& [path, values] : e.grid) grid.push_back({path, values});
  for (const auto& s : e.solvers) solvers.push_back({s.label, s.method, s.options});
  const std::string canonical =
      json{{"scenario", e.base_scenario}, {"grid", grid},     {"solvers", solvers},  {"field", e.give_field},
           {"planar", e.planar},          {"trials", trials}, {"seed", e.first_seed}}
          .dump();
  std::uint64_t hash = 14695981039346656037ULL;  // FNV-1a 64: offset basis and prime
  for (const char c : canonical) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 1099511628211ULL;
  }
  return fmt::format("{:016x}", hash);
}

namespace {

json record_to_json(const TrialRecord& r) {
  json out = {r.converged,
              r.iterations,
              r.metrics.offset_error,
              r.metrics.shape_error,
              r.metrics.magnitude_rms_error,
              r.metrics.heading_rms_error_deg,
              r.time_s,
              r.residual_rms};
  if (r.body) out.push_back(body_frame_record_to_json(*r.body));  // IMU scenarios only: other records keep 8 values
  return out;
}

TrialRecord record_from_json(const json& j) {
  TrialRecord r;
  r.converged = j.at(0).get<bool>();
  r.iterations = j.at(1).get<int>();
  r.metrics.offset_error = j.at(2).get<double>();
  r.metrics.shape_error = j.at(3).get<double>();
  r.metrics.magnitude_rms_error = j.at(4).get<double>();
  r.metrics.heading_rms_error_deg = j.at(5).get<double>();
  r.time_s = j.at(6).get<double>();
  r.residual_rms = j.at(7).get<double>();
  if (j.size() > 8) r.body = body_frame_record_from_json(j.at(8));
  return r;
}

}  // namespace

TrialResults run_trials(const Experiment& e, const ComparisonOptions& options) {
  const int trials = options.trials > 0 ? options.trials : e.trials;
  if (options.shard_count < 1 || options.shard < 1 || options.shard > options.shard_count) {
    throw InputError(fmt::format("--shard {}/{}: expected i/n with 1 <= i <= n", options.shard, options.shard_count));
  }
  TrialResults out;
  out.experiment = e.name;
  out.description = e.description;
  out.trials = trials;
  out.first_seed = e.first_seed;
  for (const auto& s : e.solvers) out.solvers.push_back(s.label);
  // The cells, first grid axis slowest.
  auto& cells = out.cells;
  cells.assign(1, {});
  for (const auto& [path, values] : e.grid) {
    std::vector<std::vector<std::pair<std::string, json>>> next;
    for (const auto& cell : cells) {
      for (const json& v : values) {
        next.push_back(cell);
        next.back().emplace_back(path, v);
      }
    }
    cells = std::move(next);
  }
  std::vector<const Solver*> solvers;
  for (const auto& s : e.solvers) solvers.push_back(&find_solver(s.method));
  for (const Solver* s : solvers) out.external_process.push_back(runs_external_process(*s));

  check_seeds(e.first_seed, trials, e.name);
  check_result_memory(cells.size(), trials, solvers.size(), e.name);
  out.digest = experiment_digest(e, trials);
  out.shard = options.shard;
  out.shard_count = options.shard_count;
  const std::size_t n_solvers = solvers.size(), n_items = cells.size() * static_cast<std::size_t>(trials);
  out.items.assign(n_items, json());
  std::vector<std::size_t> mine;  // this shard's items
  for (std::size_t item = 0; item < n_items; ++item) {
    if (static_cast<int>(item % static_cast<std::size_t>(trials)) % options.shard_count == options.shard - 1)
      mine.push_back(item);
  }
  const auto run_item = [&](std::size_t item) {
    const auto& cell = cells[item / static_cast<std::size_t>(trials)];
    const int trial = static_cast<int>(item % static_cast<std::size_t>(trials));
    const Scenario scenario =
        scenario_from_json(cell_scenario(e, cell, e.first_seed + static_cast<unsigned long long>(trial)), e.name);
    const Recording rec = simulate(scenario);
    TrialBound bound, inlier_bound;
    if (!e.planar && scenario.noise_sigma > 0.0) {
      const Samples<3> noise_free = rec.truth.noise_free_readings(rec.body_field);
      const auto squared = [](const CramerRaoBound& b) {
        return b.valid ? TrialBound{true, b.offset_rms * b.offset_rms, b.shape_rms * b.shape_rms,
                                    b.magnitude_rms * b.magnitude_rms}
                       : TrialBound{};
      };
      bound = squared(cramer_rao_bound(rec.truth.calibration(), noise_free, scenario.noise_sigma));
      if (!rec.outlier_indices.empty()) {
        // The bound of the inliers alone (docs/algorithms.md (A.62)): what a fit that found and ignored every
        // gross error could reach. outlier_indices is sorted.
        Samples<3> inliers(3, noise_free.cols() - static_cast<Eigen::Index>(rec.outlier_indices.size()));
        Eigen::Index kept = 0;
        for (Eigen::Index i = 0; i < noise_free.cols(); ++i) {
          if (!std::binary_search(rec.outlier_indices.begin(), rec.outlier_indices.end(), static_cast<int>(i)))
            inliers.col(kept++) = noise_free.col(i);
        }
        inlier_bound = squared(cramer_rao_bound(rec.truth.calibration(), inliers, scenario.noise_sigma));
      }
    }
    json records = json::array();
    for (std::size_t s = 0; s < n_solvers; ++s) {
      TrialRecord r;
      if (e.planar) {
        if (solvers[s]->supports_planar()) {
          const Samples<2> horizontal = rec.raw.topRows<2>();
          r = run_solver<2>(*solvers[s], e.solvers[s], horizontal, rec.truth,
                            e.give_field ? rec.truth.horizontal_field() : 0.0, scenario.units);
        }
      } else if (solvers[s]->supports_spatial()) {
        r = run_solver<3>(*solvers[s], e.solvers[s], rec.raw, rec.truth, e.give_field ? rec.truth.field_norm() : 0.0,
                          scenario.units, scenario.imu.enabled ? &rec : nullptr);
      }
      records.push_back(record_to_json(r));
    }
    const auto bound_json = [](const TrialBound& b) {
      return b.valid ? json{b.offset_sq, b.shape_sq, b.magnitude_sq} : json();
    };
    out.items[item] = {{"bound", bound_json(bound)}, {"solvers", records}};
    // Only trials with gross outliers have it: the others' inliers are all their samples.
    if (inlier_bound.valid) out.items[item]["inlier_bound"] = bound_json(inlier_bound);
  };

  // A pool over this shard's items; every result lands in its own slot.
  const int threads =
      std::max(1, options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency()));
  std::atomic<std::size_t> next{0}, done{0};
  std::mutex mutex;
  std::exception_ptr failure;
  const auto start = std::chrono::steady_clock::now();
  const auto worker = [&] {
    for (std::size_t k; (k = next.fetch_add(1)) < mine.size();) {
      try {
        run_item(mine[k]);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(mutex);
        if (!failure) failure = std::current_exception();
        next = mine.size();
      }
      const std::size_t finished = ++done;
      if (options.progress) {
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        const std::lock_guard<std::mutex> lock(mutex);
        options.progress({e.name, finished, mine.size(), elapsed});
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  return out;
}

json trials_to_json(const TrialResults& r) {
  json cells = json::array();
  for (const auto& cell : r.cells) {
    json c = json::array();
    for (const auto& [path, value] : cell) c.push_back({path, value});
    cells.push_back(c);
  }
  return {{"experiment", r.experiment}, {"description", r.description},
          {"trials", r.trials},         {"first_seed", r.first_seed},
          {"solvers", r.solvers},       {"cells", cells},
          {"digest", r.digest},         {"shard", {r.shard, r.shard_count}},
          {"items", r.items},           {"external_process", r.external_process}};
}

TrialResults trials_from_json(const json& doc, const std::string& source) {
  try {
    TrialResults r;
    r.experiment = doc.at("experiment").get<std::string>();
    r.description = doc.at("description").get<std::string>();
    r.trials = doc.at("trials").get<int>();
    r.first_seed = doc.at("first_seed").get<unsigned long long>();
    r.solvers = doc.at("solvers").get<std::vector<std::string>>();
    for (const json& c : doc.at("cells")) {
      std::vector<std::pair<std::string, json>> cell;
      for (const json& axis : c) cell.emplace_back(axis.at(0).get<std::string>(), axis.at(1));
      r.cells.push_back(cell);
    }
    r.items = doc.at("items").get<std::vector<json>>();
    r.digest = doc.at("digest").get<std::string>();
    r.shard = doc.at("shard").at(0).get<int>();
    r.shard_count = doc.at("shard").at(1).get<int>();
    r.external_process = doc.contains("external_process") ? doc.at("external_process").get<std::vector<bool>>()
                                                          : std::vector<bool>(r.solvers.size(), false);
    if (r.external_process.size() != r.solvers.size())
      throw std::invalid_argument("one external_process flag per solver");
    if (r.shard_count < 1 || r.shard < 1 || r.shard > r.shard_count) throw std::invalid_argument("shard out of range");
    if (r.items.size() != r.cells.size() * static_cast<std::size_t>(r.trials))
      throw std::invalid_argument("item count");
    // Every item as reduce_trials reads it, here, so that a malformed one is refused as the file's fault.
    for (std::size_t i = 0; i < r.items.size(); ++i) {
      const json& item = r.items[i];
      if (item.is_null()) continue;  // another shard's
      const json& records = item.at("solvers");
      if (!records.is_array() || records.size() != r.solvers.size()) {
        throw std::invalid_argument(fmt::format("item {}: expected one record per solver ({})", i, r.solvers.size()));
      }
      for (const json& record : records) record_from_json(record);
      for (const char* key : {"bound", "inlier_bound"}) {
        if (!item.contains(key) && std::string(key) == "inlier_bound") continue;  // trials without outliers
        const json& bound = item.at(key);
        if (!bound.is_null() && (!bound.is_array() || bound.size() != 3)) {
          throw std::invalid_argument(fmt::format("item {}: expected a {} of 3 numbers or null", i, key));
        }
        for (const json& value : bound) value.get<double>();
      }
    }
    return r;
  } catch (const std::exception& e) {
    throw InputError(fmt::format("{}: not a trials file of `magbench compare --shard` ({})", source, e.what()));
  }
}

TrialResults merge_trials(const std::vector<TrialResults>& shards, const std::vector<std::string>& sources) {
  if (shards.empty()) throw InputError("merge: no shard directories given");
  TrialResults merged = shards.front();
  // One run's shards, each once, all of them: the digests name the run, the shard numbers the slices.
  std::map<int, std::string> source_of_shard;  // a map: a shard file may claim any n
  for (std::size_t k = 0; k < shards.size(); ++k) {
    const TrialResults& s = shards[k];
    if (s.digest != merged.digest || s.shard_count != merged.shard_count) {
      throw InputError(
          fmt::format("{}: a shard of another run (experiment digest {}, shard {}/{}) than {} (digest {}, "
                      "{} shards): merge the shards of one `compare --shard` run",
                      sources[k], s.digest, s.shard, s.shard_count, sources[0], merged.digest, merged.shard_count));
    }
    const auto [it, inserted] = source_of_shard.emplace(s.shard, sources[k]);
    if (!inserted)
      throw InputError(
          fmt::format("{}: shard {}/{} is given twice (also {})", sources[k], s.shard, s.shard_count, it->second));
  }
  if (static_cast<int>(source_of_shard.size()) != merged.shard_count) {
    std::vector<std::string> missing;
    for (int i = 1; i <= merged.shard_count && missing.size() < 5; ++i) {
      if (!source_of_shard.count(i)) missing.push_back(fmt::format("{}/{}", i, merged.shard_count));
    }
    throw InputError(fmt::format("merge: {} of the run's {} shards given; shard {}{} missing: every shard is needed",
                                 source_of_shard.size(), merged.shard_count, fmt::join(missing, ", "),
                                 merged.shard_count - static_cast<int>(source_of_shard.size()) > 5 ? ", ..." : ""));
  }
  merged.shard = 1;
  merged.shard_count = 1;
  for (std::size_t k = 1; k < shards.size(); ++k) {
    const TrialResults& s = shards[k];
    if (s.experiment != merged.experiment || s.trials != merged.trials || s.first_seed != merged.first_seed ||
        s.solvers != merged.solvers || s.cells != merged.cells || s.description != merged.description) {
      throw InputError(fmt::format("{}: a shard of another run ({} vs {}): same experiment, trials and seed needed",
                                   sources[k], s.experiment, merged.experiment));
    }
    for (std::size_t i = 0; i < s.items.size(); ++i) {
      if (s.items[i].is_null()) continue;
      if (!merged.items[i].is_null())
        throw InputError(fmt::format("{}: trial item {} is also in another shard", sources[k], i));
      merged.items[i] = s.items[i];
    }
  }
  for (std::size_t i = 0; i < merged.items.size(); ++i) {
    if (merged.items[i].is_null()) {
      throw InputError(fmt::format("merge: trial {} of cell {} is in no shard: a shard is missing",
                                   i % static_cast<std::size_t>(merged.trials),
                                   i / static_cast<std::size_t>(merged.trials) + 1));
    }
  }
  return merged;
}

std::vector<ComparisonRow> reduce_trials(const TrialResults& results) {
  const std::size_t trials = static_cast<std::size_t>(results.trials);
  std::vector<ComparisonRow> rows;
  // Any trial with gross outliers gives every row the ratios to the inliers' bound (a trial without
  // outliers: its inliers are all its samples, the same bound).
  const bool outliers = std::any_of(results.items.begin(), results.items.end(),
                                    [](const json& item) { return item.is_object() && item.contains("inlier_bound"); });
  // In (cell, solver, trial) order, whatever ran where.
  for (std::size_t c = 0; c < results.cells.size(); ++c) {
    for (std::size_t s = 0; s < results.solvers.size(); ++s) {
      ComparisonRow row;
      row.cell = results.cells[c];
      row.solver = results.solvers[s];
      row.external_process = s < results.external_process.size() && results.external_process[s];
      row.trials = results.trials;
      std::vector<double> offset, shape, magnitude, heading, iterations, times, residuals;
      std::vector<BodyFrameRecord> body;
      bool imu = false;
      double bound_offset = 0.0, bound_shape = 0.0, bound_magnitude = 0.0;
      double inlier_offset = 0.0, inlier_shape = 0.0, inlier_magnitude = 0.0;
      bool bounded = true, inlier_bounded = true;
      for (std::size_t t = 0; t < trials; ++t) {
        const json& item = results.items[c * trials + t];
        if (item.is_null())
          throw InputError(fmt::format("{}: trial {} of cell {} has not run", results.experiment, t, c + 1));
        const TrialRecord r = record_from_json(item.at("solvers").at(s));
        times.push_back(r.time_s);
        imu = imu || r.body.has_value();
        if (!r.converged) {
          ++row.failures;
          continue;
        }
        iterations.push_back(r.iterations);
        residuals.push_back(r.residual_rms);
        offset.push_back(r.metrics.offset_error);
        shape.push_back(r.metrics.shape_error);
        magnitude.push_back(r.metrics.magnitude_rms_error);
        heading.push_back(r.metrics.heading_rms_error_deg);
        if (r.body) body.push_back(*r.body);
        const json& bound = item.at("bound");
        bounded = bounded && !bound.is_null();
        if (!bound.is_null()) {
          bound_offset += bound.at(0).get<double>();
          bound_shape += bound.at(1).get<double>();
          bound_magnitude += bound.at(2).get<double>();
          const json& inlier = item.contains("inlier_bound") ? item.at("inlier_bound") : bound;
          inlier_bounded = inlier_bounded && !inlier.is_null();
          if (!inlier.is_null()) {
            inlier_offset += inlier.at(0).get<double>();
            inlier_shape += inlier.at(1).get<double>();
            inlier_magnitude += inlier.at(2).get<double>();
          }
        }
      }
      row.median_iterations = median(iterations);
      row.offset_rms = rms(offset);
      row.offset_p95 = percentile95(offset);
      row.shape_rms = rms(shape);
      row.shape_p95 = percentile95(shape);
      row.magnitude_rms = rms(magnitude);
      row.magnitude_p95 = percentile95(magnitude);
      row.heading_rms_deg = rms(heading);
      row.heading_p95_deg = percentile95(heading);
      if (bounded && !offset.empty()) {
        const double n = static_cast<double>(offset.size());
        row.offset_over_bound = row.offset_rms / std::sqrt(bound_offset / n);
        row.shape_over_bound = row.shape_rms / std::sqrt(bound_shape / n);
        row.magnitude_over_bound = row.magnitude_rms / std::sqrt(bound_magnitude / n);
        if (outliers && inlier_bounded) {
          row.offset_over_inlier_bound = row.offset_rms / std::sqrt(inlier_offset / n);
          row.shape_over_inlier_bound = row.shape_rms / std::sqrt(inlier_shape / n);
          row.magnitude_over_inlier_bound = row.magnitude_rms / std::sqrt(inlier_magnitude / n);
        }
      }
      row.inlier_bound = outliers;
      row.median_time_s = median(times);
      row.residual_rms = rms(residuals);
      if (imu) row.body_frame = reduce_body_frame(body);
      rows.push_back(std::move(row));
    }
  }
  return rows;
}

std::vector<ComparisonRow> run_comparison(const Experiment& e, const ComparisonOptions& options) {
  return reduce_trials(run_trials(e, options));
}

namespace {

const char* const kFigures[] = {
    "trials",          "failures",          "median_iterations", "offset_rms",           "offset_p95",
    "shape_rms",       "shape_p95",         "magnitude_rms",     "magnitude_p95",        "heading_rms_deg",
    "heading_p95_deg", "offset_over_bound", "shape_over_bound",  "magnitude_over_bound", "residual_rms"};

std::vector<double> figures(const ComparisonRow& r) {
  return {static_cast<double>(r.trials),
          static_cast<double>(r.failures),
          r.median_iterations,
          r.offset_rms,
          r.offset_p95,
          r.shape_rms,
          r.shape_p95,
          r.magnitude_rms,
          r.magnitude_p95,
          r.heading_rms_deg,
          r.heading_p95_deg,
          r.offset_over_bound,
          r.shape_over_bound,
          r.magnitude_over_bound,
          r.residual_rms};
}

// The ratios to the inliers' bound: present when the experiment has gross outliers (ComparisonRow::inlier_bound),
// after every other column, so that the columns before them keep their places.
const char* const kInlierFigures[] = {"offset_over_inlier_bound", "shape_over_inlier_bound",
                                      "magnitude_over_inlier_bound"};

bool any_inlier_bound(const std::vector<ComparisonRow>& rows) {
  return std::any_of(rows.begin(), rows.end(), [](const ComparisonRow& r) { return r.inlier_bound; });
}

std::vector<double> inlier_figures(const ComparisonRow& r) {
  return {r.offset_over_inlier_bound, r.shape_over_inlier_bound, r.magnitude_over_inlier_bound};
}

// Body-frame columns: present when any row has them (an IMU scenario), zeros for a row without.
bool any_body_frame(const std::vector<ComparisonRow>& rows) {
  return std::any_of(rows.begin(), rows.end(), [](const ComparisonRow& r) { return r.body_frame.has_value(); });
}

std::vector<double> body_figures(const ComparisonRow& r) {
  return body_frame_figure_values(r.body_frame.value_or(BodyFrameFigures{}));
}

std::string cell_value(const json& v) { return v.is_string() ? v.get<std::string>() : v.dump(); }

// A CSV field, quoted (RFC 4180) when it holds a comma or a quote, as a JSON object value does.
std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (const char c : text) {
    if (c == '"') quoted.push_back('"');
    quoted.push_back(c);
  }
  quoted.push_back('"');
  return quoted;
}

std::string header_of(const std::vector<ComparisonRow>& rows) {
  std::string header;
  if (!rows.empty()) {
    for (const auto& [path, value] : rows.front().cell) header += fmt::format("{},", path);
  }
  header += "solver";
  return header;
}

}  // namespace

std::string comparison_csv(const std::vector<ComparisonRow>& rows) {
  std::string out = header_of(rows);
  for (const char* f : kFigures) out += fmt::format(",{}", f);
  const bool body = any_body_frame(rows);
  if (body) {
    for (const std::string& f : body_frame_figure_names()) out += fmt::format(",{}", f);
  }
  const bool inlier = any_inlier_bound(rows);
  if (inlier) {
    for (const char* f : kInlierFigures) out += fmt::format(",{}", f);
  }
  out += "\n";
  for (const auto& r : rows) {
    for (const auto& [path, value] : r.cell) out += fmt::format("{},", csv_field(cell_value(value)));
    out += r.solver;
    for (const double v : figures(r)) out += fmt::format(",{}", number(v));
    if (body) {
      for (const double v : body_figures(r)) out += fmt::format(",{}", number(v));
    }
    if (inlier) {
      for (const double v : inlier_figures(r)) out += fmt::format(",{}", number(v));
    }
    out += '\n';
  }
  return out;
}

std::string comparison_time_csv(const std::vector<ComparisonRow>& rows) {
  std::string out = fmt::format("{},median_time_s,timing\n", header_of(rows));
  for (const auto& r : rows) {
    for (const auto& [path, value] : r.cell) out += fmt::format("{},", csv_field(cell_value(value)));
    out += fmt::format("{},{},{}\n", r.solver, number(r.median_time_s),
                       r.external_process ? "external_process" : "in_process");
  }
  return out;
}

json comparison_json(const std::string& name, const std::string& description, const std::vector<ComparisonRow>& rows) {
  json list = json::array();
  for (const auto& r : rows) {
    json row = json::object();
    json cell = json::object();
    for (const auto& [path, value] : r.cell) cell[path] = value;
    row["cell"] = cell;
    row["solver"] = r.solver;
    const std::vector<double> values = figures(r);
    for (std::size_t k = 0; k < values.size(); ++k) row[kFigures[k]] = values[k];
    if (any_body_frame(rows)) {
      const std::vector<double> body = body_figures(r);
      for (std::size_t k = 0; k < body.size(); ++k) row[body_frame_figure_names()[k]] = body[k];
    }
    if (any_inlier_bound(rows)) {
      const std::vector<double> inlier = inlier_figures(r);
      for (std::size_t k = 0; k < inlier.size(); ++k) row[kInlierFigures[k]] = inlier[k];
    }
    list.push_back(row);
  }
  return {{"experiment", name}, {"description", description}, {"rows", list}};
}

std::string comparison_markdown(const std::string& name, const std::string& description,
                                const std::vector<ComparisonRow>& rows) {
  std::string out = fmt::format("# {}\n\n{}\n\n", name, description);
  out +=
      "Errors against the simulation's truth over the trials that converged: RMS (95th percentile); "
      "`/ bound` is the RMS error over the RMS Cramer-Rao bound of the same trials (`-` without one).\n\n";
  std::string head = "|", rule = "|";
  if (!rows.empty()) {
    for (const auto& [path, value] : rows.front().cell) {
      head += fmt::format(" {} |", path);
      rule += "---|";
    }
  }
  // With gross outliers, the ratios to the bound of each trial's inliers alone beside those to all samples'.
  const bool inlier = any_inlier_bound(rows);
  if (inlier) {
    out +=
        "`/ inlier bound` is the same RMS error over the RMS bound of each trial's inliers alone (the samples "
        "without a gross error): what a fit that found and ignored every outlier could reach.\n\n";
  }
  out += fmt::format(
      "{} solver | failures | offset | shape | magnitude | heading (deg) | offset / bound | shape / bound | "
      "magnitude / bound |{}\n{}---|---|---|---|---|---|---|---|---|{}\n",
      head, inlier ? " offset / inlier bound | shape / inlier bound | magnitude / inlier bound |" : "", rule,
      inlier ? "---|---|---|" : "");
  const auto ratio = [](double v) { return v > 0.0 ? fmt::format("{:.3f}", v) : std::string("-"); };
  for (const auto& r : rows) {
    out += '|';
    for (const auto& [path, value] : r.cell) out += fmt::format(" {} |", cell_value(value));
    if (r.failures == r.trials) {
      out += fmt::format(" {} | {} of {} | - | - | - | - | - | - | - |{}\n", r.solver, r.failures, r.trials,
                         inlier ? " - | - | - |" : "");
      continue;
    }
    out += fmt::format(
        " {} | {} of {} | {:.3g} ({:.3g}) | {:.3g} ({:.3g}) | {:.3g} ({:.3g}) | {:.3g} ({:.3g}) | {} | {} | {} |",
        r.solver, r.failures, r.trials, r.offset_rms, r.offset_p95, r.shape_rms, r.shape_p95, r.magnitude_rms,
        r.magnitude_p95, r.heading_rms_deg, r.heading_p95_deg, ratio(r.offset_over_bound), ratio(r.shape_over_bound),
        ratio(r.magnitude_over_bound));
    if (inlier) {
      out += fmt::format(" {} | {} | {} |", ratio(r.offset_over_inlier_bound), ratio(r.shape_over_inlier_bound),
                         ratio(r.magnitude_over_inlier_bound));
    }
    out += '\n';
  }
  if (any_body_frame(rows)) {
    out +=
        "\nIn the body frame (each converged fit aligned to the accelerometer; no rotation fitted): RMS (95th "
        "percentile) of the rotation error and of a level compass's heading error, aligned and without alignment "
        "(the symmetric fit), and the RMS dip spread.\n\n";
    out += fmt::format(
        "{} solver | alignment failures | rotation (deg) | heading aligned (deg) | heading unaligned (deg) | "
        "dip spread (deg) |\n{}---|---|---|---|---|---|\n",
        head, rule);
    for (const auto& r : rows) {
      out += '|';
      for (const auto& [path, value] : r.cell) out += fmt::format(" {} |", cell_value(value));
      const BodyFrameFigures f = r.body_frame.value_or(BodyFrameFigures{});
      out += fmt::format(" {} | {} | {:.3g} ({:.3g}) | {:.3g} ({:.3g}) | {:.3g} ({:.3g}) | {:.3g} |\n", r.solver,
                         f.alignment_failures, f.rotation_rms_deg, f.rotation_p95_deg, f.heading_rms_deg,
                         f.heading_p95_deg, f.unaligned_heading_rms_deg, f.unaligned_heading_p95_deg,
                         f.dip_spread_rms_deg);
    }
  }
  return out;
}

}  // namespace magbench
