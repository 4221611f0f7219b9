#include "magbench/solvers/robust.hpp"

#include <fmt/format.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "magbench/models/statistics.hpp"
#include "magbench/solvers/refinement.hpp"
#include "magbench/solvers/registry.hpp"  // the typed struct's default choices for init: the registry's solvers

namespace magbench {
namespace {

// Below this share of the raw field a residual is round-off, not noise: noise-free data keep every sample.
constexpr double kRoundOffShare = 1e-9;

// Each sample's distance from the fitted ellipsoid along its normal, raw units (docs/algorithms.md (A.58)):
// with x = W (y - o), r = (|x| - F) / |W^T x / |x||, the first-order distance (the Sampson distance) that
// sensor-frame noise of standard deviation sigma gives a spread of sigma, whatever W.
template <int Dim>
std::vector<double> distances(const Calibration<Dim>& cal, const Samples<Dim>& samples) {
  std::vector<double> r(static_cast<std::size_t>(samples.cols()));
  const Matrix<Dim>& w = cal.compensation_matrix;
  for (Eigen::Index i = 0; i < samples.cols(); ++i) {
    const Vector<Dim> x = w * (samples.col(i) - cal.offset);
    const double n = x.norm();
    const double gradient = n > 0.0 ? (w.transpose() * x).norm() / n : 0.0;
    r[static_cast<std::size_t>(i)] = gradient > 0.0 ? (n - cal.field_norm) / gradient : INFINITY;
  }
  return r;
}

template <int Dim>
Samples<Dim> columns(const Samples<Dim>& samples, const std::vector<Eigen::Index>& kept) {
  Samples<Dim> out(Dim, static_cast<Eigen::Index>(kept.size()));
  for (std::size_t j = 0; j < kept.size(); ++j) out.col(static_cast<Eigen::Index>(j)) = samples.col(kept[j]);
  return out;
}

}  // namespace

OptionTable<RobustOptions> RobustOptions::table() {
  std::vector<std::string> starts = refinement_starts(registered_solvers(), "robust");
  starts.pop_back();  // "identity": a fit of the data is needed to judge them
  return table(std::move(starts));
}

OptionTable<RobustOptions> RobustOptions::table(std::vector<std::string> starts) {
  OptionTable<RobustOptions> table;
  table
      .choice("init", &RobustOptions::init, std::move(starts),
              "the fit repeated on the kept samples, whose residuals judge every sample")
      .real("threshold", &RobustOptions::threshold, 2.0, 1e3,
            "reject samples whose distance from the fit exceeds this many robust sd (1.4826 MAD) of the kept ones")
      .choice("refine", &RobustOptions::refine, {"ceres", "ml", "none"},
              "the final fit of the kept samples: ceres, ml, or none (init's fit of them)")
      .integer("max_rounds", &RobustOptions::max_rounds, 1, 1000, "at most this many fits before the refinement")
      .choice("uncertainty", &RobustOptions::uncertainty, {"on", "off"},
              "the refinement's parameter standard deviations (of the kept samples' fit)");
  return table;
}

std::vector<OptionSpec> RobustSolver::option_specs() const {
  std::vector<std::string> starts = refinement_starts(solvers_(), name());
  starts.pop_back();  // "identity"
  return RobustOptions::table(std::move(starts)).specs();
}

bool RobustSolver::rotation_invariant(const OptionValues& values, FitKind kind) const {
  if (kind != FitKind::kFull) return false;
  const RobustOptions typed = RobustOptions::table({}).read(values);
  // The kept set depends on the residuals only; the fits must rotate with the data.
  const OptionValues none = OptionValues::parse(named(typed.init).option_specs(), {}, typed.init);
  return named(typed.init).rotation_invariant(none, kind);
}

std::string RobustSolver::float_precision_scope() const {
  return "samples rounded to float; the residuals, the fits of the kept samples (their moment passes) and the "
         "refinement in double";
}

std::optional<WorkingMemory> RobustSolver::working_memory(int buffer_samples, Precision precision) const {
  // The buffer, and per sample a residual (double) and the kept samples' copy (3 doubles); the refinement's
  // own (solvers/working_memory.cpp) on top.
  const auto refinement = named("ceres").working_memory(buffer_samples, precision);
  if (!refinement) return std::nullopt;
  WorkingMemory memory = *refinement;
  const std::size_t per_sample = (1 + 3) * sizeof(double) + sizeof(Eigen::Index);
  memory.solve_bytes += static_cast<std::size_t>(buffer_samples) * per_sample;
  memory.basis = fmt::format("ceres' (below) and {} bytes per sample (a residual, a kept index and the kept copy): {}",
                             per_sample, refinement->basis);
  return memory;
}

const Solver& RobustSolver::named(const std::string& solver_name) const {
  for (const auto& solver : solvers_()) {
    if (solver->name() == solver_name) return *solver;
  }
  throw InputError(fmt::format("robust: no solver named '{}' to fit with", solver_name));
}

template <int Dim>
SolverSummary<Dim> RobustSolver::solve_robust(const SolverInput<Dim>& input) const {
  const RobustOptions typed = typed_options<RobustOptions>(input.values, input.options);
  const Solver& fit_solver = named(typed.init);
  SolverOptions fit_options = input.options;
  fit_options.method_options.clear();
  fit_options.canonical_form.reset();  // W as the fit computed it: its residuals need no decomposition
  fit_options.fit_kind = input.kind;
  const auto kinds = fit_solver.fit_kinds();
  if (std::find(kinds.begin(), kinds.end(), input.kind) == kinds.end()) fit_options.fit_kind.reset();

  const Samples<Dim>& samples = input.samples;
  std::vector<Eigen::Index> kept(static_cast<std::size_t>(samples.cols()));
  for (Eigen::Index i = 0; i < samples.cols(); ++i) kept[static_cast<std::size_t>(i)] = i;
  SolverSummary<Dim> fit;
  double sigma = 0.0;
  int rounds = 0;
  bool settled = false;
  // (A.59)-(A.60): fit the kept samples, judge every sample by its distance from that fit against the kept
  // samples' robust spread, until the kept set is the one just fitted.
  while (!settled && rounds < typed.max_rounds) {
    fit = rounds == 0 ? fit_solver.solve(samples, fit_options) : fit_solver.solve(columns(samples, kept), fit_options);
    ++rounds;
    if (!fit.converged()) {
      if (rounds == 1) return fit;  // the data themselves: the fit's own refusal or failure, and its reason
      return SolverSummary<Dim>::Failure(SolverStatus::kNumericalFailure,
                                         fmt::format("the fit of the {} samples kept after {} rounds failed: {}",
                                                     kept.size(), rounds - 1, fit.message));
    }
    const std::vector<double> r = distances(fit.calibration, samples);
    std::vector<double> kept_r;
    kept_r.reserve(kept.size());
    for (const Eigen::Index i : kept) kept_r.push_back(r[static_cast<std::size_t>(i)]);
    const double raw_field =
        fit.calibration.field_norm / std::pow(std::abs(fit.calibration.compensation_matrix.determinant()), 1.0 / Dim);
    sigma = std::max(robust_sigma(kept_r, 0.0), kRoundOffShare * raw_field);
    std::vector<Eigen::Index> next;
    next.reserve(kept.size());
    for (Eigen::Index i = 0; i < samples.cols(); ++i) {
      if (std::abs(r[static_cast<std::size_t>(i)]) <= typed.threshold * sigma) next.push_back(i);
    }
    settled = next == kept;
    kept = std::move(next);
  }

  const Eigen::Index rejected = samples.cols() - static_cast<Eigen::Index>(kept.size());
  SolverSummary<Dim> summary;
  if (typed.refine == RobustOptions::Refinement::kNone && settled) {
    summary = std::move(fit);  // init's fit of exactly the kept samples
  } else {
    const Samples<Dim> kept_samples = columns(samples, kept);
    if (typed.refine == RobustOptions::Refinement::kNone) {
      summary = fit_solver.solve(kept_samples, fit_options);
    } else {
      const Solver& refinement = named(typed.refine == RobustOptions::Refinement::kMl ? "ml" : "ceres");
      SolverOptions refine_options = input.options;
      refine_options.canonical_form.reset();
      refine_options.method_options = {"init=" + typed.init, typed.uncertainty ? "uncertainty=on" : "uncertainty=off"};
      summary = refinement.solve(kept_samples, refine_options);
    }
    if (!summary.converged()) {
      summary.message = fmt::format("the refinement of the {} samples kept failed: {}", kept.size(), summary.message);
      if (summary.status == SolverStatus::kInvalidInput) summary.status = SolverStatus::kNumericalFailure;
      return summary;
    }
  }
  summary.iterations = rounds;
  summary.history.clear();
  summary.diagnostics.emplace_back("rejected_samples", static_cast<double>(rejected));
  summary.diagnostics.emplace_back("rejected_share",
                                   static_cast<double>(rejected) / static_cast<double>(samples.cols()));
  summary.diagnostics.emplace_back("residual_sigma", sigma);
  summary.diagnostics.emplace_back("rejection_rounds", rounds);
  summary.diagnostics.emplace_back("kept_set_settled", settled ? 1.0 : 0.0);
  return summary;
}

SolverSummary<3> RobustSolver::solve_spatial(const SolverInput<3>& input) const { return solve_robust<3>(input); }
SolverSummary<2> RobustSolver::solve_planar(const SolverInput<2>& input) const { return solve_robust<2>(input); }

}  // namespace magbench
