#include "quality/recommend.hpp"

#include <fmt/format.h>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>

#include "models/metrics.hpp"
#include "simulate/random.hpp"
#include "solvers/registry.hpp"

namespace magbench {
namespace {

// The corrected-magnitude spread relative to the field.
double spread(const Calibration<3>& cal, const Samples<3>& raw) { return cal.residual_rms(raw) / cal.field_norm; }

Samples<3> fold(const Samples<3>& raw, int folds, int k, bool held_out) {
  std::vector<Eigen::Index> keep;
  for (Eigen::Index i = 0; i < raw.cols(); ++i) {
    if ((i % folds == k) == held_out) keep.push_back(i);
  }
  Samples<3> out(3, static_cast<Eigen::Index>(keep.size()));
  for (std::size_t j = 0; j < keep.size(); ++j) out.col(static_cast<Eigen::Index>(j)) = raw.col(keep[j]);
  return out;
}

// The recording's own directions under a known truth, with Gaussian noise of the estimated sigma.
Samples<3> simulated(const Truth& truth, const Samples<3>& directions, double sigma, Random& rng) {
  Samples<3> raw = (truth.distortion_matrix * (truth.field_norm() * directions)).colwise() + truth.offset;
  for (Eigen::Index i = 0; i < raw.cols(); ++i) {
    for (int k = 0; k < 3; ++k) raw(k, i) += sigma * rng.normal();
  }
  return raw;
}

}  // namespace

Recommendation recommend_solver(const Samples<3>& raw, const RecommendOptions& options, const InspectOptions& inspect_options) {
  Recommendation rec;
  rec.quality = inspect_recording(raw, inspect_options);
  if (rec.quality.preliminary_method.empty()) {
    throw InputError("the samples lie in a plane: no 3-D calibration can be recommended (for a level compass use --planar "
                     "with calibrate)");
  }
  const Calibration<3>& reference = rec.quality.preliminary;
  const Samples<3> directions = reference.apply(raw).colwise().normalized();
  Truth truth;
  truth.distortion_matrix = reference.compensation_matrix.inverse();
  truth.offset = reference.offset;
  const double incl = deg_to_rad(options.inclination_deg);
  truth.field_vector = reference.field_norm * Vector3(std::cos(incl), 0.0, std::sin(incl));
  // Solvers see the field they would see on the recording.
  SolverOptions solver_options;
  solver_options.field_norm = options.field_norm;

  for (const auto& solver : registered_solvers()) {
    if (!solver->supports_spatial()) continue;
    SolverScore s;
    s.method = solver->name();
    std::vector<double> times;
    const SolverSummary<3> full = solver->solve(raw, solver_options);
    times.push_back(full.wall_time_s);
    s.converged = full.converged();
    if (!s.converged) {
      s.failure = full.BriefReport();
      rec.ranked.push_back(s);
      continue;
    }
    s.fit_spread = spread(full.calibration, raw);
    double held_sum = 0.0;
    Eigen::Index held_count = 0;
    for (int k = 0; k < options.folds; ++k) {
      const SolverSummary<3> part = solver->solve(fold(raw, options.folds, k, false), solver_options);
      times.push_back(part.wall_time_s);
      if (!part.converged()) {
        s.converged = false;
        s.failure = fmt::format("fold {} of {}: {}", k + 1, options.folds, part.BriefReport());
        break;
      }
      const Samples<3> held = fold(raw, options.folds, k, true);
      held_sum += std::pow(spread(part.calibration, held), 2) * static_cast<double>(held.cols());
      held_count += held.cols();
    }
    if (!s.converged) {
      rec.ranked.push_back(s);
      continue;
    }
    s.held_out_spread = std::sqrt(held_sum / static_cast<double>(held_count));
    std::nth_element(times.begin(), times.begin() + static_cast<std::ptrdiff_t>(times.size() / 2), times.end());
    s.time_us = 1e6 * times[times.size() / 2];
    s.within_budget = !options.budget_us || s.time_us <= *options.budget_us;

    // The same recordings for every solver: one random stream per trial.
    double offset_sum = 0.0, shape_sum = 0.0, heading_sum = 0.0;
    int ok = 0;
    for (int t = 0; t < options.trials; ++t) {
      Random rng(options.seed + 0x9E3779B97F4A7C15ull * static_cast<std::uint64_t>(t + 1));
      const Samples<3> sim = simulated(truth, directions, rec.quality.noise_sigma, rng);
      const SolverSummary<3> fit = solver->solve(sim, solver_options);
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
    rec.ranked.push_back(s);
  }

  // Qualified first (converged everywhere, within budget), then by simulated heading error, then held-out spread.
  auto qualified = [](const SolverScore& s) { return s.converged && s.within_budget && s.simulated_failures == 0; };
  std::stable_sort(rec.ranked.begin(), rec.ranked.end(), [&](const SolverScore& a, const SolverScore& b) {
    if (qualified(a) != qualified(b)) return qualified(a);
    if (a.converged != b.converged) return a.converged;
    if (a.heading_rms_deg != b.heading_rms_deg) return a.heading_rms_deg < b.heading_rms_deg;
    return a.held_out_spread < b.held_out_spread;
  });
  if (rec.ranked.empty() || !qualified(rec.ranked.front())) {
    rec.reason = options.budget_us ? fmt::format("no solver converged on every fold and trial within {} us", *options.budget_us)
                                   : "no solver converged on every fold and trial";
    return rec;
  }
  // Headings within 10 % of the best are equally good for a compass: among those solvers, a one-pass solver
  // is preferred to an iterative refinement (the same accuracy for a fraction of the time: a class, not a
  // timing, so the choice does not vary by run), then the smallest offset error decides.
  const SolverScore& most_accurate = rec.ranked.front();
  std::vector<const SolverScore*> candidates;
  for (const auto& s : rec.ranked) {
    if (qualified(s) && s.heading_rms_deg <= 1.1 * most_accurate.heading_rms_deg) candidates.push_back(&s);
  }
  const bool any_single_pass = std::any_of(candidates.begin(), candidates.end(),
                                           [](const SolverScore* s) { return find_solver(s->method).reads_samples_once(); });
  const SolverScore* chosen = nullptr;
  for (const SolverScore* s : candidates) {
    if (any_single_pass && !find_solver(s->method).reads_samples_once()) continue;
    if (chosen == nullptr || s->offset_rms < chosen->offset_rms) chosen = s;
  }
  rec.recommended = chosen->method;
  const std::string heading =
      chosen == &most_accurate
          ? fmt::format("the smallest heading error on simulated recordings like this one ({:.3g} deg RMS)",
                        chosen->heading_rms_deg)
          : fmt::format("a heading error of {:.3g} deg RMS on simulated recordings like this one ({} has the best, "
                        "{:.3g} deg; within 10 % counts as equal)",
                        chosen->heading_rms_deg, most_accurate.method, most_accurate.heading_rms_deg);
  rec.reason = fmt::format("{}: {}, {}offset error {:.3g} raw units RMS (the smallest among the equals); held-out "
                           "magnitude spread {:.3g} %",
                           chosen->method, heading, any_single_pass ? "a single pass over the data, " : "",
                           chosen->offset_rms, 100.0 * chosen->held_out_spread);
  return rec;
}

}  // namespace magbench
