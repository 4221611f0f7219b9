// `ardupilot`: ArduPilot's onboard compass calibration as the vehicle runs it on the recording, fed one
// sample at a time in file order (solvers/ardupilot_fit.hpp; docs/firmware-ardupilot.md). Works in
// milligauss. Success, failure and the calibration are the firmware's: a stream that ends before the
// calibrator completes, or a fit the firmware rejects (with retries off), is a failure with its reason.
// Mathematics: docs/algorithms.md#ardupilot, (A.43); the firmware's steps: docs/firmware-ardupilot.md.
#pragma once

#include <vector>

#include "magbench/models/types.hpp"
#include "magbench/solvers/ardupilot_fit.hpp"
#include "magbench/solvers/solver.hpp"

namespace magbench {

// What one run of the calibrator over a stream ends with.
struct ArduPilotRun {
  ardupilot::Status status = ardupilot::Status::kRunningStepOne;  // running_*: the stream ended first
  ardupilot::Params params;   // radius, ofs, diag, offdiag (mG, the firmware's param_t)
  float scale_factor = 0.0f;  // fix_radius()'s scale, 0 when not asked (as without a GPS fix)
  float fitness_mG = 0.0f;    // get_fitness(): the RMS residual over the buffer
  int samples_collected = 0;  // in the buffer at the end
  int samples_thinned = 0;    // dropped by the last thinning
  int attempts = 1;
  int fit_steps = 0;                  // LM steps of the last attempt
  long samples_read = 0;              // stream samples consumed until the calibrator finished
  std::vector<Eigen::Index> buffer;   // stream index of each buffered sample, in buffer order
  std::vector<std::string> failures;  // one line per failed attempt
};

// Runs the calibrator over the samples (milligauss, one per column) in column order, stopping when it
// succeeds or fails for good.
ArduPilotRun run_ardupilot(const Samples<3>& samples_mG, const ardupilot::Settings& settings = {});

// A buffer policy for other solvers: the column indices of the samples ArduPilot's calibrator holds in
// its sample buffer when it finishes (success, or a failure it does not retry), or when the stream ends
// if it never finishes. On success these are the samples its final fit used (the firmware frees the
// buffer right after; the fit saw their int16 x 8 quantised values, not the originals). Order: buffer slot
// order (after a thinning, slots are not in stream order); no index repeats; at most 300 of them.
std::vector<Eigen::Index> ardupilot_buffer(const Samples<3>& samples_mG, const ardupilot::Settings& settings = {});

// The options of `ardupilot`, typed (docs/options.md): the firmware's parameters and how the ground station
// starts the calibration. Milligauss, as the firmware.
struct ArduPilotOptions {
  // --opt fitness_mG: COMPASS_CAL_FIT, the RMS residual sqrt(mean (|y - ofs| ... - radius)^2) the final fit
  // must reach to be accepted, mG.
  double fitness_mG = 16.0;
  // --opt offset_max_mG: COMPASS_OFFS_MAX, the bound on each offset component, mG.
  int offset_max_mG = 1800;
  // --opt retry: restart on a failed fit and keep reading the stream (autoretry), or fail on the first.
  bool retry = true;
  // --opt fix_radius: later firmware's check of the fitted radius against the expected field (--field, the
  // WMM intensity) and its scale factor; fails as BAD_RADIUS beyond a 1.5x correction.
  bool fix_radius = false;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  static OptionTable<ArduPilotOptions> table();
  bool operator==(const ArduPilotOptions&) const = default;
};

class ArduPilotSolver final : public Solver {
 public:
  std::string name() const override { return "ardupilot"; }
  std::string description() const override {
    return "ArduPilot's onboard compass calibrator (CompassCalibrator, float LM on a 300-sample buffer) run on "
           "the stream in file order; milligauss; fails as the vehicle does";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull}; }
  std::vector<OptionSpec> option_specs() const override { return ArduPilotOptions::table().specs(); }
  bool reads_samples_once() const override { return false; }
  const char* working_units() const override { return "mG"; }
  // Counted from the firmware's own declarations in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;
  std::string float_precision_scope() const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
};

}  // namespace magbench
