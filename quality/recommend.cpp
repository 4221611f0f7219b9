#include "magbench/quality/recommend.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>

#include "magbench/models/metrics.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/simulate/random.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench {
namespace {

// The corrected-magnitude spread relative to the field.
template <int Dim>
double spread(const Calibration<Dim>& cal, const Samples<Dim>& raw) {
  return cal.residual_rms(raw) / cal.field_norm;
}

// Fold k of the cross-validation: the samples i with i mod folds == k (held out) or the others; the held-out
// side leaves out the given sorted indices (the outliers).
template <int Dim>
Samples<Dim> fold(const Samples<Dim>& raw, int folds, int k, bool held_out,
                  const std::vector<Eigen::Index>& left_out = {}) {
  std::vector<Eigen::Index> keep;
  for (Eigen::Index i = 0; i < raw.cols(); ++i) {
    if ((i % folds == k) != held_out) continue;
    if (held_out && std::binary_search(left_out.begin(), left_out.end(), i)) continue;
    keep.push_back(i);
  }
  Samples<Dim> out(Dim, static_cast<Eigen::Index>(keep.size()));
  for (std::size_t j = 0; j < keep.size(); ++j) out.col(static_cast<Eigen::Index>(j)) = raw.col(keep[j]);
  return out;
}

template <int Dim>
Calibration<Dim> preliminary_of(const InspectReport& q) {
  Calibration<Dim> c;
  c.compensation_matrix = q.preliminary.compensation_matrix.topLeftCorner<Dim, Dim>();
  c.offset = q.preliminary.offset.head<Dim>();
  c.field_norm = q.preliminary.field_norm;
  return c;
}

// The truth of the simulated recordings: the preliminary fit, a field at the given inclination (3-D), or a
// horizontal field of the fitted magnitude (2-D, the exact planar model of Truth::planar_calibration).
template <int Dim>
Truth truth_of(const Calibration<Dim>& reference, double inclination_rad) {
  Truth truth;
  truth.distortion_matrix.topLeftCorner<Dim, Dim>() = reference.compensation_matrix.inverse();
  truth.offset.head<Dim>() = reference.offset;
  const double f = reference.field_norm;
  truth.field_vector = Dim == 3 ? Vector3(f * std::cos(inclination_rad), 0.0, f * std::sin(inclination_rad))
                                : Vector3(f, 0.0, f * std::tan(inclination_rad));
  return truth;
}

// The recording's own directions under the known truth, with Gaussian noise of the estimated sigma; the
// samples inspect flagged as outliers are kept as recorded, so that the simulation has the same outliers.
template <int Dim>
Samples<Dim> simulated(const Calibration<Dim>& reference, const Samples<Dim>& directions, const Samples<Dim>& raw,
                       const InspectReport& quality, Random& rng) {
  const Matrix<Dim> distortion = reference.compensation_matrix.inverse();
  Samples<Dim> sim = (distortion * (reference.field_norm * directions)).colwise() + reference.offset;
  for (Eigen::Index i = 0; i < sim.cols(); ++i) {
    for (int k = 0; k < Dim; ++k) sim(k, i) += quality.noise_sigma * rng.normal();
  }
  for (const Eigen::Index i : quality.outlier_indices) sim.col(i) = raw.col(i);
  return sim;
}

struct Candidate {
  const Solver* solver;
  std::vector<std::string> options;
};

template <int Dim>
std::vector<Candidate> candidates(const InspectReport& quality, const RecommendOptions& options) {
  std::vector<Candidate> out;
  for (const auto& solver : registered_solvers()) {
    if (solver->working_units() != nullptr && options.data_units.empty()) continue;  // they need the data's units
    if (Dim == 3 ? solver->supports_spatial() : solver->supports_planar()) out.push_back({solver.get(), {}});
  }
  for (const std::string& method : options.also_methods) {
    const Solver* solver = &find_solver(method);
    const bool listed = std::any_of(out.begin(), out.end(),
                                    [&](const Candidate& c) { return c.solver == solver && c.options.empty(); });
    if (!listed) out.push_back({solver, {}});
  }
  // inspect advises a robust loss when it finds outliers: try it.
  if (quality.outliers > 0) {
    for (const char* loss : {"loss=huber", "loss=cauchy"}) out.push_back({&find_solver("ceres"), {loss}});
  }
  return out;
}

template <int Dim>
SolverScore score(const Candidate& c, const Samples<Dim>& raw, const Recommendation& rec,
                  const Calibration<Dim>& reference, const Samples<Dim>& directions, const RecommendOptions& options) {
  const Solver& solver = *c.solver;
  SolverOptions solver_options;  // solvers see the field they would see on the recording
  solver_options.field_norm = options.field_norm;
  solver_options.method_options = c.options;
  solver_options.data_units = options.data_units;
  solver_options.canonical_form.reset();  // scored by what W^T W and the offset determine
  solver_options.method_options.insert(solver_options.method_options.end(), options.constraint_options.begin(),
                                       options.constraint_options.end());
  SolverScore s;
  s.method = solver.name();
  s.options = c.options;
  std::vector<double> times;
  const SolverSummary<Dim> full = solver.solve(raw, solver_options);
  times.push_back(full.wall_time_s);
  s.converged = full.converged();
  if (!s.converged) {
    s.failure = full.BriefReport();
    return s;
  }
  s.fit_spread = spread(full.calibration, raw);
  const std::vector<Eigen::Index> none;
  const std::vector<Eigen::Index>& left_out = rec.held_out_excludes_outliers ? rec.quality.outlier_indices : none;
  double held_sum = 0.0;
  Eigen::Index held_count = 0;
  for (int k = 0; k < options.folds; ++k) {
    const SolverSummary<Dim> part = solver.solve(fold(raw, options.folds, k, false), solver_options);
    times.push_back(part.wall_time_s);
    if (!part.converged()) {
      s.converged = false;
      s.failure = fmt::format("fold {} of {}: {}", k + 1, options.folds, part.BriefReport());
      return s;
    }
    const Samples<Dim> held = fold(raw, options.folds, k, true, left_out);
    held_sum += std::pow(spread(part.calibration, held), 2) * static_cast<double>(held.cols());
    held_count += held.cols();
  }
  s.held_out_spread = std::sqrt(held_sum / static_cast<double>(held_count));
  s.time_us = 1e6 * median_high(times);
  s.within_budget = !options.budget_us || s.time_us <= *options.budget_us;

  // The same recordings for every solver: one random stream per trial.
  const Truth truth = truth_of(reference, deg_to_rad(options.inclination_deg));
  double offset_sum = 0.0, shape_sum = 0.0, heading_sum = 0.0;
  int ok = 0;
  for (int t = 0; t < options.trials; ++t) {
    Random rng(options.seed + 0x9E3779B97F4A7C15ull * static_cast<std::uint64_t>(t + 1));
    const SolverSummary<Dim> fit =
        solver.solve(simulated(reference, directions, raw, rec.quality, rng), solver_options);
    if (!fit.converged()) {
      ++s.simulated_failures;
      continue;
    }
    const ErrorMetrics m = evaluate_calibration(fit.calibration, truth);
    offset_sum += m.offset_error * m.offset_error;
    shape_sum += m.shape_error * m.shape_error;
    heading_sum += m.heading_rms_error_deg * m.heading_rms_error_deg;
    ++ok;
  }
  if (ok > 0) {
    s.offset_rms = std::sqrt(offset_sum / ok);
    s.shape_rms = std::sqrt(shape_sum / ok);
    s.heading_rms_deg = std::sqrt(heading_sum / ok);
  }
  return s;
}

bool qualified(const SolverScore& s) { return s.converged && s.within_budget && s.simulated_failures == 0; }

}  // namespace

void rank_scores(Recommendation& rec, const RecommendOptions& options) {
  double best_held = INFINITY;
  for (const auto& s : rec.ranked) {
    if (qualified(s)) best_held = std::min(best_held, s.held_out_spread);
  }
  for (auto& s : rec.ranked)
    s.fits_recording = qualified(s) && s.held_out_spread <= (1.0 + kHeldOutTolerance) * best_held;
  // Those that fit the recording by simulated heading error, then the other qualified ones by held-out spread,
  // then the rest.
  const auto group = [](const SolverScore& s) { return s.fits_recording ? 0 : qualified(s) ? 1 : s.converged ? 2 : 3; };
  std::stable_sort(rec.ranked.begin(), rec.ranked.end(), [&](const SolverScore& a, const SolverScore& b) {
    if (group(a) != group(b)) return group(a) < group(b);
    if (group(a) == 0 && a.heading_rms_deg != b.heading_rms_deg) return a.heading_rms_deg < b.heading_rms_deg;
    return a.held_out_spread < b.held_out_spread;
  });
  if (rec.ranked.empty() || !rec.ranked.front().fits_recording) {
    rec.reason = options.budget_us
                     ? fmt::format("no solver converged on every fold and trial within {} us", *options.budget_us)
                     : "no solver converged on every fold and trial";
    return;
  }
  const SolverScore& most_accurate = rec.ranked.front();
  std::vector<const SolverScore*> equals;
  for (const auto& s : rec.ranked) {
    if (s.fits_recording && s.heading_rms_deg <= (1.0 + kHeadingTolerance) * most_accurate.heading_rms_deg)
      equals.push_back(&s);
  }
  const auto single_pass = [](const SolverScore* s) { return find_solver(s->method).reads_samples_once(); };
  const bool any_single_pass = std::any_of(equals.begin(), equals.end(), single_pass);
  const SolverScore* chosen = nullptr;
  for (const SolverScore* s : equals) {
    if (any_single_pass && !single_pass(s)) continue;
    if (chosen == nullptr || s->offset_rms < chosen->offset_rms) chosen = s;
  }
  // With outliers, the solver that finds them and fits the other samples alone is chosen among the equals
  // (docs/algorithms.md#robust): a few simulated trials cannot tell it from a robust loss by their offset
  // error, but the outliers experiment can (20 % outliers: robust within 1.2x the inliers' bound, the best
  // loss about 2x it).
  const bool outliers = rec.quality.outliers > 0;
  const auto rejects_outliers = [&](const SolverScore* s) { return outliers && s->method == kRobustMethod; };
  for (const SolverScore* s : equals) {
    if (rejects_outliers(s) && s->options.empty()) chosen = s;
  }
  rec.recommended = chosen->method;
  rec.recommended_options = chosen->options;
  const std::string heading =
      chosen == &most_accurate
          ? fmt::format("the smallest heading error on simulated recordings like this one ({:.3g} deg RMS)",
                        chosen->heading_rms_deg)
          : fmt::format(
                "a heading error of {:.3g} deg RMS on simulated recordings like this one ({} has the best, "
                "{:.3g} deg; within 10 % counts as equal)",
                chosen->heading_rms_deg, most_accurate.label(), most_accurate.heading_rms_deg);
  rec.reason = fmt::format(
      "{}: held-out magnitude spread {:.3g} % on the recording (the best {:.3g} %; within 5 % counts "
      "as equal), {}, {}offset error {:.3g} raw units RMS ({})",
      chosen->label(), 100.0 * chosen->held_out_spread, 100.0 * best_held, heading,
      any_single_pass && !rejects_outliers(chosen) ? "a single pass over the data, " : "", chosen->offset_rms,
      rejects_outliers(chosen) ? "the recording has outliers: robust finds them and fits the other samples alone"
                               : "the smallest among the equals");
}

namespace {

template <int Dim>
Recommendation recommend(const Samples<Dim>& raw, const RecommendOptions& options, InspectReport quality) {
  Recommendation rec;
  rec.planar = Dim == 2;
  rec.quality = std::move(quality);
  rec.held_out_excludes_outliers = rec.quality.outliers > 0;
  const Calibration<Dim> reference = preliminary_of<Dim>(rec.quality);
  const Samples<Dim> directions = reference.apply(raw).colwise().normalized();
  for (const Candidate& c : candidates<Dim>(rec.quality, options))
    rec.ranked.push_back(score<Dim>(c, raw, rec, reference, directions, options));
  rank_scores(rec, options);
  return rec;
}

}  // namespace

std::string SolverScore::label() const {
  return options.empty() ? method : fmt::format("{} {}", method, fmt::join(options, " "));
}

Recommendation recommend_solver(const Samples<3>& raw, const RecommendOptions& options,
                                const InspectOptions& inspect_options) {
  InspectReport quality = inspect_recording(raw, inspect_options);
  if (quality.preliminary_method.empty()) {
    throw InputError(
        "the samples lie in a plane: no 3-D calibration can be recommended (for a level compass: "
        "recommend --planar)");
  }
  return recommend<3>(raw, options, std::move(quality));
}

Recommendation recommend_planar_solver(const Samples<2>& raw, const RecommendOptions& options,
                                       const InspectOptions& inspect_options) {
  return recommend<2>(raw, options, inspect_planar_recording(raw, inspect_options));
}

}  // namespace magbench
