#include "magbench/solvers/ardupilot.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cmath>

namespace magbench {
namespace {

Eigen::MatrixXd column(const ardupilot::Vec3f& v) {
  Eigen::MatrixXd m(3, 1);
  m << v.x, v.y, v.z;
  return m;
}

Eigen::MatrixXd scalar(double v) { return Eigen::MatrixXd::Constant(1, 1, v); }

// The firmware's soft-iron matrix from diag and offdiag (CompassCalibrator.cpp @32c5e6b, calc_residual):
// it corrects a reading as S (raw + ofs).
Matrix3 softiron(const ardupilot::Params& q) {
  const ardupilot::Vec3f d = q.diag(), o = q.offdiag();
  Matrix3 s;
  s << d.x, o.x, o.y, o.x, d.y, o.z, o.y, o.z, d.z;
  return s;
}

std::string why_unfinished(const ArduPilotRun& run) {
  using ardupilot::Status;
  if (run.status == Status::kFailed || run.status == Status::kBadRadius) {
    return fmt::format("the calibrator failed ({}): {}", ardupilot::status_name(run.status),
                       run.failures.empty() ? std::string("no reason recorded") : run.failures.back());
  }
  const bool step_one = run.status == Status::kRunningStepOne;
  std::string text = fmt::format(
      "the stream ended ({} samples) before the calibrator completed: still in {} of attempt {}, {} of {} samples "
      "in its buffer ({}); record a longer, slower rotation through all orientations",
      run.samples_read, step_one ? "step one (sphere fit)" : "step two (ellipsoid fit)", run.attempts,
      run.samples_collected, ardupilot::kNumSamples,
      run.samples_collected < ardupilot::kNumSamples ? "new samples must differ in direction from every stored one"
                                                     : "the fit steps need one sample each");
  if (!run.failures.empty()) text += fmt::format("; earlier attempts: {}", fmt::join(run.failures, "; "));
  return text;
}

}  // namespace

ArduPilotRun run_ardupilot(const Samples<3>& samples_mG, const ardupilot::Settings& settings) {
  ardupilot::Calibrator calibrator(settings);
  for (Eigen::Index i = 0; i < samples_mG.cols() && calibrator.running(); ++i) {
    // The compass backend hands the calibrator a Vector3f: the reading rounded to float.
    const ardupilot::Vec3f sample{static_cast<float>(samples_mG(0, i)), static_cast<float>(samples_mG(1, i)),
                                  static_cast<float>(samples_mG(2, i))};
    calibrator.feed(sample, static_cast<long>(i));
  }
  ArduPilotRun run;
  run.status = calibrator.status();
  run.params = calibrator.params();
  run.scale_factor = calibrator.scale_factor();
  run.fitness_mG = std::sqrt(calibrator.mean_squared_residual());
  run.samples_collected = calibrator.samples_collected();
  run.samples_thinned = calibrator.samples_thinned();
  run.attempts = calibrator.attempt();
  run.fit_steps = calibrator.attempt_fit_steps();
  run.samples_read = calibrator.samples_read();
  for (const long source : calibrator.buffer_sources()) run.buffer.push_back(static_cast<Eigen::Index>(source));
  run.failures = calibrator.failures();
  return run;
}

std::vector<Eigen::Index> ardupilot_buffer(const Samples<3>& samples_mG, const ardupilot::Settings& settings) {
  return run_ardupilot(samples_mG, settings).buffer;
}

std::vector<OptionSpec> ArduPilotSolver::option_specs() const {
  return {
      {"fitness_mG",
       OptionSpec::Kind::kReal,
       "16",
       "COMPASS_CAL_FIT: the RMS residual (mG) the final fit must reach to be accepted (the vehicle applies it to "
       "its primary external compass and twice it, 32 by default, to internal and secondary ones)",
       {},
       0.01,
       1000.0,
       ""},
      {"offset_max_mG",
       OptionSpec::Kind::kInteger,
       "1800",
       "COMPASS_OFFS_MAX: each offset component (mG) must stay below this",
       {},
       1.0,
       32767.0,
       ""},
      {"retry",
       OptionSpec::Kind::kChoice,
       "on",
       "restart the calibration on a failed fit and keep reading the stream (MAV_CMD_DO_START_MAG_CAL autoretry, "
       "as Mission Planner and QGroundControl start it); off: the first failure is final",
       {"on", "off"},
       0,
       0,
       ""},
      {"fix_radius",
       OptionSpec::Kind::kChoice,
       "off",
       "on: later firmware's WMM radius check and scale factor, with --field as the expected field (fails as "
       "BAD_RADIUS beyond a 1.5x correction)",
       {"off", "on"},
       0,
       0,
       ""},
  };
}

SolverSummary<3> ArduPilotSolver::solve_spatial(const SolverInput<3>& input) const {
  SolverSummary<3> summary;
  ardupilot::Settings settings;
  settings.fitness_mG = static_cast<float>(input.values.real("fitness_mG"));
  settings.offset_max_mG = static_cast<std::uint16_t>(input.values.integer("offset_max_mG"));
  settings.retry = input.values.text("retry") == "on";
  if (input.values.text("fix_radius") == "on") {
    if (!input.options.field_norm) {
      summary.status = SolverStatus::kInvalidInput;
      summary.message = "--opt fix_radius=on needs the expected field: give --field (the WMM intensity there)";
      return summary;
    }
    settings.expected_radius_mG = static_cast<float>(*input.options.field_norm);
  }
  const ArduPilotRun run = run_ardupilot(input.samples, settings);

  // Filled in place (a local copied in trips GCC 12's -Wmaybe-uninitialized on the short strings).
  FirmwareReport& report = summary.firmware.emplace();
  report.firmware = "ardupilot";
  report.units = "mG";
  report.values = {{"ofs", column(run.params.offset())},
                   {"diag", column(run.params.diag())},
                   {"offdiag", column(run.params.offdiag())},
                   {"radius", scalar(run.params.radius())},
                   {"fitness", scalar(run.fitness_mG)}};
  report.counts = {{"accepted_samples", run.samples_collected},
                   {"samples_read", static_cast<long long>(run.samples_read)},
                   {"samples_thinned", run.samples_thinned},
                   {"attempts", run.attempts}};
  if (settings.expected_radius_mG) report.values.emplace_back("scale_factor", scalar(run.scale_factor));
  report.words = {{"status", ardupilot::status_name(run.status)}};
  if (!run.failures.empty()) report.words.emplace_back("failures", fmt::format("{}", fmt::join(run.failures, "; ")));
  summary.iterations = run.fit_steps;

  if (run.status != ardupilot::Status::kSuccess) {
    // calibrate exits 1 on any status but converged and invalid input.
    summary.status = SolverStatus::kNumericalFailure;
    summary.message = why_unfinished(run);
    summary.firmware->words.emplace_back("reason", summary.message);
    return summary;
  }
  // The vehicle corrects as scale * S (raw + ofs) (AP_Compass_Backend::correct_field; scale 0 = unused),
  // so o = -ofs and W = scale * S, whose corrected magnitude is the fitted radius (times the scale).
  const double scale = run.scale_factor > 0.0f ? run.scale_factor : 1.0;
  const ardupilot::Vec3f ofs = run.params.offset();
  summary.status = SolverStatus::kConverged;
  summary.calibration.offset = -Vector3(ofs.x, ofs.y, ofs.z);
  summary.calibration.compensation_matrix = scale * softiron(run.params);
  summary.calibration.field_norm = scale * run.params.radius();
  return summary;
}

}  // namespace magbench
