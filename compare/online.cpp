#include "magbench/compare/online.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>

#include "magbench/io/json_io.hpp"
#include "magbench/models/calibration.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "magbench/solvers/streaming.hpp"

namespace magbench {
namespace {

using json = nlohmann::json;

struct DriftCase {
  std::string name;
  std::string kind = "none";  // none, ramp, step
  double size = 0.0;          // share of the field
  double at = 0.5;            // step: share of the recording
  Vector3 direction = Vector3::UnitX();
};

struct Estimator {
  std::string label, method;
  std::vector<std::string> options;
  bool streaming = false;
  double half_life = 0.0;  // 0: none
  bool ramp_filter = false;
};

struct OnlineExperiment {
  std::string name, description;
  json scenario;
  int samples = 8000, every = 100, trials = 10;
  unsigned long long seed = 1;
  std::vector<DriftCase> drifts;
  std::vector<Estimator> estimators;  // streaming first, then batch
};

[[noreturn]] void bad(const std::string& source, const std::string& what) {
  throw InputError(fmt::format("{}: {}", source, what));
}

Vector3 vector_of(const json& value, const std::string& source, const std::string& what) {
  if (!value.is_array() || value.size() != 3 ||
      !std::all_of(value.begin(), value.end(), [](const json& v) { return v.is_number(); })) {
    bad(source, what + ": expected 3 numbers");
  }
  const Vector3 v(value[0].get<double>(), value[1].get<double>(), value[2].get<double>());
  if (!(v.norm() > 0.0)) bad(source, what + ": must be a non-zero vector");
  return v.normalized();
}

std::vector<std::string> options_of(const json& entry, const std::string& source) {
  std::vector<std::string> options;
  if (!entry.contains("options")) return options;
  if (!entry["options"].is_array()) bad(source, "\"options\" must be a list of \"key=value\"");
  for (const json& o : entry["options"]) {
    if (!o.is_string()) bad(source, "\"options\" must be a list of \"key=value\"");
    options.push_back(o.get<std::string>());
  }
  return options;
}

OnlineExperiment parse(const json& doc, const std::string& source, const std::string& base_dir) {
  if (!doc.is_object()) bad(source, "expected a JSON object");
  OnlineExperiment e;
  e.name = std::filesystem::path(source).stem().string();
  for (const auto& [key, value] : doc.items()) {
    if (key == "description" && value.is_string()) {
      e.description = value.get<std::string>();
    } else if (key == "scenario" && value.is_string()) {
      e.scenario = read_json_file((std::filesystem::path(base_dir) / value.get<std::string>()).string());
    } else if ((key == "samples" || key == "every" || key == "trials") && value.is_number_integer() &&
               value.get<long long>() >= 1 && value.get<long long>() <= 10000000) {
      (key == "samples" ? e.samples : key == "every" ? e.every : e.trials) = value.get<int>();
    } else if (key == "seed" && value.is_number_unsigned()) {
      e.seed = value.get<unsigned long long>();
    } else if (key == "drifts" && value.is_array() && !value.empty()) {
      for (const json& d : value) {
        DriftCase c;
        if (!d.is_object() || !d.contains("name") || !d["name"].is_string()) bad(source, "each drift needs a \"name\"");
        c.name = d["name"].get<std::string>();
        c.kind = d.value("kind", std::string("none"));
        if (c.kind != "none" && c.kind != "ramp" && c.kind != "step")
          bad(source, fmt::format("drift \"{}\": kind must be none, ramp or step", c.name));
        c.size = d.value("size", 0.0);
        c.at = d.value("at", 0.5);
        if (!(c.size >= 0.0 && c.size < 10.0) || !(c.at > 0.0 && c.at < 1.0))
          bad(source, fmt::format("drift \"{}\": size in 0 .. 10, at in (0, 1)", c.name));
        c.direction = c.kind == "step" ? Vector3(1.0, 1.0, 0.0).normalized() : Vector3::UnitX();
        if (d.contains("direction"))
          c.direction = vector_of(d["direction"], source, fmt::format("drift \"{}\" direction", c.name));
        e.drifts.push_back(c);
      }
    } else if ((key == "track" || key == "solvers") && value.is_array()) {
      for (const json& s : value) {
        if (!s.is_object() || !s.contains("method") || !s["method"].is_string())
          bad(source, fmt::format("each of \"{}\" needs a \"method\"", key));
        Estimator est;
        est.method = s["method"].get<std::string>();
        est.options = options_of(s, source);
        est.streaming = key == "track";
        if (est.streaming) {
          est.half_life = s.value("half_life", 0.0);
          const std::string drift = s.value("drift", std::string("none"));
          if (drift != "none" && drift != "ramp")
            bad(source, fmt::format("track \"{}\": drift must be none or ramp", est.method));
          est.ramp_filter = drift == "ramp";
          if (est.ramp_filter && !(est.half_life >= 1.0))
            bad(source, "a track with \"drift\": \"ramp\" needs \"half_life\" >= 1");
        }
        est.label = s.value("label", est.method);
        const Solver& solver = find_solver(est.method);  // InputError for an unknown name
        if (est.streaming) {
          SolverOptions options;
          options.method_options = est.options;
          if (std::string why = StreamingCalibrator<3>::refusal(solver, options); !why.empty()) {
            bad(source, fmt::format("track \"{}\": {}", est.label, why));
          }
        }
        e.estimators.push_back(est);
      }
    } else {
      bad(source,
          fmt::format("unknown or malformed field \"{}\" (expected description, scenario, samples, every, drifts, "
                      "track, solvers, trials, seed)",
                      key));
    }
  }
  if (!e.scenario.is_object()) bad(source, "needs a \"scenario\" (a file name)");
  if (e.drifts.empty()) bad(source, "needs a non-empty \"drifts\" list");
  std::stable_partition(e.estimators.begin(), e.estimators.end(), [](const Estimator& x) { return x.streaming; });
  return e;
}

// One trial's recording and its offset at every sample.
struct DriftedRecording {
  Samples<3> raw;
  Samples<3> offset;  // truth, per sample
  double field = 0.0;
};

DriftedRecording drifted(const OnlineExperiment& e, const DriftCase& d, unsigned long long seed) {
  json doc = e.scenario;
  doc["seed"] = seed;
  doc["sampling"]["samples"] = e.samples;
  const double field = doc["field"]["magnitude"].get<double>();
  if (d.kind == "ramp") {
    doc["drift"] = {{"offset", d.size * field}, {"direction", {d.direction(0), d.direction(1), d.direction(2)}}};
  }
  const Recording rec = simulate(scenario_from_json(doc, e.name));
  DriftedRecording out;
  out.raw = rec.raw;
  out.field = field;
  out.offset = rec.truth.offset.replicate(1, rec.raw.cols());
  const double n = static_cast<double>(rec.raw.cols());
  for (Eigen::Index i = 0; i < rec.raw.cols(); ++i) {
    if (d.kind == "ramp") {
      out.offset.col(i) += (static_cast<double>(i) / (n - 1.0) - 0.5) * d.size * field * d.direction;
    } else if (d.kind == "step" && static_cast<double>(i) >= d.at * n) {
      out.offset.col(i) += d.size * field * d.direction;
      out.raw.col(i) += d.size * field * d.direction;
    }
  }
  return out;
}

struct Timing {
  double update_s = 0.0, solve_s = 0.0;
  long long updates = 0, solves = 0;
};

// The error (share of the field) at every row of a streaming estimator; NaN where it has no calibration.
std::vector<double> track_errors(const Estimator& est, const DriftedRecording& rec, int every, Timing& timing) {
  SolverOptions options;
  options.field_norm = rec.field;
  options.method_options = est.options;
  options.canonical_form.reset();  // W as solved: only the offset is scored, the ramp filter reads W as solved
  StreamingCalibrator<3> calibrator(find_solver(est.method), options, est.half_life);
  OffsetRampFilter<3> filter(std::max(est.half_life, 1.0));
  std::vector<double> errors;
  const Eigen::Index n = rec.raw.cols();
  auto chunk_start = std::chrono::steady_clock::now();
  for (Eigen::Index i = 0; i < n; ++i) {
    const Vector3 y = rec.raw.col(i);
    if (est.ramp_filter) filter.update(y);
    calibrator.update(y);
    if ((i + 1) % every != 0 && i + 1 != n) continue;
    const auto solve_start = std::chrono::steady_clock::now();
    timing.update_s += std::chrono::duration<double>(solve_start - chunk_start).count();
    const SolverSummary<3> summary = calibrator.current();
    chunk_start = std::chrono::steady_clock::now();
    timing.solve_s += std::chrono::duration<double>(chunk_start - solve_start).count();
    ++timing.solves;
    std::optional<Vector3> offset;
    if (summary.converged()) offset = summary.calibration.offset;
    if (est.ramp_filter) {
      if (summary.converged()) filter.set_shape(summary.calibration, calibrator.moments().samples());
      offset =
          filter.started() && summary.converged() ? std::optional<Vector3>(filter.calibration().offset) : std::nullopt;
    }
    errors.push_back(offset ? (*offset - rec.offset.col(i)).norm() / rec.field : std::nan(""));
  }
  timing.updates += n;
  return errors;
}

double rms_of(const std::vector<double>& v) {
  if (v.empty()) return std::nan("");
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

double p95_of(const std::vector<double>& v) { return v.empty() ? std::nan("") : percentile95(v); }

json number(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }
std::string csv_number(double x) { return std::isfinite(x) ? fmt::format("{:.6g}", x) : std::string(); }

}  // namespace

bool is_online_experiment(const nlohmann::json& document) { return document.is_object() && document.contains("track"); }

OnlineOutputs run_online_experiment(const nlohmann::json& document, const std::string& source,
                                    const std::string& base_dir, int trials_override) {
  const OnlineExperiment e = parse(document, source, base_dir);
  const int trials = trials_override > 0 ? trials_override : e.trials;
  std::vector<Timing> timings(e.estimators.size());
  json rows = json::array(), timeline = json::array();
  std::string results_csv = "drift,estimator,kind,trials,failures,final_offset_rms,final_offset_p95,tail_offset_rms\n";
  std::string timeline_csv = "drift,estimator,sample,offset_rms\n";
  std::string summary = fmt::format(
      "# {}\n\n{}\n\nOffset error at the last sample, % of the field (RMS over {} trials; "
      "tail: RMS over the second half of the rows):\n\n| drift | estimator | final RMS | "
      "final p95 | tail RMS | failures |\n|---|---|---|---|---|---|\n",
      e.name, e.description, trials);
  for (const DriftCase& d : e.drifts) {
    std::vector<DriftedRecording> recordings;
    for (int t = 0; t < trials; ++t) recordings.push_back(drifted(e, d, e.seed + static_cast<unsigned long long>(t)));
    for (std::size_t k = 0; k < e.estimators.size(); ++k) {
      const Estimator& est = e.estimators[k];
      std::vector<double> finals, tails;
      std::vector<std::vector<double>> per_row;  // [row][trial], finite only
      std::vector<long long> row_samples;
      int failures = 0;
      for (const DriftedRecording& rec : recordings) {
        const Eigen::Index n = rec.raw.cols();
        double final_error = std::nan("");
        if (est.streaming) {
          const std::vector<double> errors = track_errors(est, rec, e.every, timings[k]);
          if (per_row.empty()) {
            per_row.resize(errors.size());
            for (std::size_t r = 0; r < errors.size(); ++r) {
              row_samples.push_back(
                  std::min<long long>(static_cast<long long>((r + 1) * static_cast<std::size_t>(e.every)), n));
            }
          }
          for (std::size_t r = 0; r < errors.size(); ++r) {
            if (std::isfinite(errors[r])) per_row[r].push_back(errors[r]);
          }
          final_error = errors.back();
          for (std::size_t r = errors.size() / 2; r < errors.size(); ++r) {
            if (std::isfinite(errors[r])) tails.push_back(errors[r]);
          }
        } else {
          SolverOptions options;
          options.field_norm = rec.field;
          options.method_options = est.options;
          options.canonical_form.reset();  // only the offset is scored
          const auto start = std::chrono::steady_clock::now();
          const SolverSummary<3> s = find_solver(est.method).solve(rec.raw, options);
          timings[k].solve_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
          ++timings[k].solves;
          if (s.converged()) final_error = (s.calibration.offset - rec.offset.col(n - 1)).norm() / rec.field;
          if (std::isfinite(final_error)) tails.push_back(final_error);
        }
        if (std::isfinite(final_error)) {
          finals.push_back(final_error);
        } else {
          ++failures;
        }
      }
      const double final_rms = rms_of(finals), final_p95 = p95_of(finals), tail_rms = rms_of(tails);
      const char* kind = est.streaming ? "track" : "batch";
      results_csv += fmt::format("{},{},{},{},{},{},{},{}\n", d.name, est.label, kind, trials, failures,
                                 csv_number(final_rms), csv_number(final_p95), csv_number(tail_rms));
      rows.push_back({{"drift", d.name},
                      {"drift_kind", d.kind},
                      {"drift_size", d.size},
                      {"estimator", est.label},
                      {"method", est.method},
                      {"kind", kind},
                      {"half_life", est.half_life},
                      {"ramp_filter", est.ramp_filter},
                      {"trials", trials},
                      {"failures", failures},
                      {"final_offset_rms", number(final_rms)},
                      {"final_offset_p95", number(final_p95)},
                      {"tail_offset_rms", number(tail_rms)}});
      summary += fmt::format("| {} | {} | {} | {} | {} | {} |\n", d.name, est.label, csv_number(100.0 * final_rms),
                             csv_number(100.0 * final_p95), csv_number(100.0 * tail_rms), failures);
      if (est.streaming) {
        json series = {
            {"drift", d.name}, {"estimator", est.label}, {"sample", json::array()}, {"offset_rms", json::array()}};
        for (std::size_t r = 0; r < per_row.size(); ++r) {
          const double v = rms_of(per_row[r]);
          series["sample"].push_back(row_samples[r]);
          series["offset_rms"].push_back(number(v));
          timeline_csv += fmt::format("{},{},{},{}\n", d.name, est.label, row_samples[r], csv_number(v));
        }
        timeline.push_back(series);
      }
    }
  }
  OnlineOutputs out;
  out.results_csv = results_csv;
  out.timeline_csv = timeline_csv;
  out.summary_md = summary;
  out.results_json = json({{"experiment", e.name},
                           {"description", e.description},
                           {"samples", e.samples},
                           {"every", e.every},
                           {"rows", rows},
                           {"timeline", timeline}})
                         .dump(2) +
                     "\n";
  out.time_csv = "estimator,kind,ns_per_sample_update,us_per_solve\n";
  for (std::size_t k = 0; k < e.estimators.size(); ++k) {
    const Timing& t = timings[k];
    out.time_csv += fmt::format("{},{},{},{}\n", e.estimators[k].label, e.estimators[k].streaming ? "track" : "batch",
                                t.updates > 0 ? csv_number(1e9 * t.update_s / static_cast<double>(t.updates)) : "",
                                t.solves > 0 ? csv_number(1e6 * t.solve_s / static_cast<double>(t.solves)) : "");
  }
  return out;
}

}  // namespace magbench
