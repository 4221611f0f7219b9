// "Which calibration should I ship?": every registered solver on a recording (and, when the recording has
// outliers, the robust variants of `ceres`), scored without ground truth (cross-validated corrected-magnitude
// spread, convergence, time), then on simulated recordings with the same directions, sample count, noise and
// outliers, whose truth is known (offset, shape and level-compass heading errors), ranked by the rule of
// kRankingRule, with a one-line recommendation.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "magbench/models/calibration.hpp"
#include "magbench/quality/inspect.hpp"

namespace magbench {

// The rule, as printed by `magbench recommend` and stated in the README.
inline constexpr const char* kRankingRule =
    "the recording decides first: a solver whose held-out spread is within 5 % of the smallest fits the recording "
    "as well as the best; among those, simulated heading errors within 10 % of the best count as equal, a "
    "single-pass solver is preferred to an iterative refinement, then the smallest simulated offset error wins (on a "
    "recording with outliers, robust among them wins); a solver that failed on the recording, a fold or a "
    "simulated trial, or is over the budget, is not recommended";
// The solver recommended among the equals when inspect finds outliers (solvers/robust.hpp).
inline constexpr const char* kRobustMethod = "robust";
inline constexpr double kHeldOutTolerance = 0.05;  // relative, on the held-out spread
inline constexpr double kHeadingTolerance = 0.10;  // relative, on the simulated heading error

struct RecommendOptions {
  std::optional<double> field_norm;  // reference field, when known
  std::optional<double> budget_us;   // a solver slower than this per calibration is not recommended
  int folds = 5;                     // cross-validation: sample i is held out in fold i mod folds
  int trials = 20;                   // simulated recordings per solver
  double inclination_deg = 60.0;     // of the simulated field, for the heading of a level compass
  std::string data_units;            // "" unknown; given, the firmware emulations are ranked too
  std::uint64_t seed = 1;
  // --opt assignments applied to every solver on the recording, its folds and the simulated recordings
  // (recommend --mcu: mcu_constraint_options()); empty for the unconstrained ranking.
  std::vector<std::string> constraint_options;
  // Methods ranked besides the registered ones (recommend --also): an external:PATH program, or a registered
  // solver that would not be ranked otherwise. Each is find_solver's name.
  std::vector<std::string> also_methods;
};

struct SolverScore {
  std::string method;
  std::vector<std::string> options;  // --opt key=value beyond the solver's defaults (the robust variants)
  bool converged = false;
  std::string failure;           // why it did not converge on the recording
  double fit_spread = 0.0;       // RMS of |corrected| / field - 1 on the samples fitted
  double held_out_spread = 0.0;  // the same on held-out samples (cross-validated; outliers left out)
  bool fits_recording = false;   // held-out spread within kHeldOutTolerance of the best qualified one
  double time_us = 0.0;          // median wall time of a calibration of the recording (varies run to run)
  bool within_budget = true;
  int simulated_failures = 0;    // of the trials
  double offset_rms = 0.0;       // simulated: RMS offset error, raw units
  double shape_rms = 0.0;        // simulated: RMS relative error of W^T W
  double heading_rms_deg = 0.0;  // simulated: RMS heading error of a level compass, degrees

  std::string label() const;  // "ceres loss=huber"
};

struct Recommendation {
  bool planar = false;
  InspectReport quality;  // the data-quality report the simulation is built on
  bool held_out_excludes_outliers = false;
  std::vector<SolverScore> ranked;  // best first (kRankingRule)
  std::string recommended;          // empty when no solver qualifies
  std::vector<std::string> recommended_options;
  std::string reason;  // one line
};

// Orders rec.ranked by kRankingRule and fills recommended, recommended_options and reason (and each score's
// fits_recording). recommend_solver calls it; exposed to test the rule on given scores.
void rank_scores(Recommendation& rec, const RecommendOptions& options);

// 3-D recordings. Throws InputError for data no fit can use (see inspect_recording).
Recommendation recommend_solver(const Samples<3>& raw, const RecommendOptions& options,
                                const InspectOptions& inspect_options);
// 2-D recordings (a level turn, columns x,y): the planar solvers, a level compass in simulation.
Recommendation recommend_planar_solver(const Samples<2>& raw, const RecommendOptions& options,
                                       const InspectOptions& inspect_options);

}  // namespace magbench
