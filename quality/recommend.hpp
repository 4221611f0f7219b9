// "Which calibration should I ship?": every registered solver on a recording, scored without ground truth
// (cross-validated corrected-magnitude spread, convergence, time), then on simulated recordings with the
// same directions, sample count and noise, whose truth is known (offset, shape and level-compass heading
// errors), ranked, with a one-line recommendation.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "models/calibration.hpp"
#include "quality/inspect.hpp"

namespace magbench {

struct RecommendOptions {
  std::optional<double> field_norm;   // reference field, when known
  std::optional<double> budget_us;    // a solver slower than this per calibration is not recommended
  int folds = 5;                      // cross-validation: sample i is held out in fold i mod folds
  int trials = 20;                    // simulated recordings per solver
  double inclination_deg = 60.0;      // of the simulated field, for the heading of a level compass
  std::uint64_t seed = 1;
};

struct SolverScore {
  std::string method;
  bool converged = false;
  std::string failure;              // why it did not converge on the recording
  double fit_spread = 0.0;          // RMS of |corrected| / field - 1 on the samples fitted
  double held_out_spread = 0.0;     // the same on held-out samples (cross-validated)
  double time_us = 0.0;             // median wall time of a calibration of the recording (varies run to run)
  bool within_budget = true;
  int simulated_failures = 0;       // of the trials
  double offset_rms = 0.0;          // simulated: RMS offset error, raw units
  double shape_rms = 0.0;           // simulated: RMS relative error of W^T W
  double heading_rms_deg = 0.0;     // simulated: RMS heading error of a level compass, degrees
};

struct Recommendation {
  InspectReport quality;            // the data-quality report the simulation is built on
  std::vector<SolverScore> ranked;  // best first: converged, within budget, by simulated heading error
  std::string recommended;          // empty when no solver qualifies
  std::string reason;               // one line
};

// 3-D recordings. Throws InputError for data no fit can use (see inspect_recording).
Recommendation recommend_solver(const Samples<3>& raw, const RecommendOptions& options, const InspectOptions& inspect_options);

}  // namespace magbench
