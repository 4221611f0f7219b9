// The body frame in experiments (issue 15): for a scenario with an `imu` section, each converged fit is aligned
// to the simulated accelerometer (alignment/estimator.hpp, as `calibrate --accel` does) and scored with no
// best-fit rotation (models/body_frame.hpp), beside the same fit in its symmetric form (what `calibrate` ships
// without --accel). These records and columns exist only for such scenarios, so the outputs of experiments
// without an IMU keep their bytes.
#pragma once

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

#include "magbench/models/calibration.hpp"
#include "magbench/simulate/simulator.hpp"

namespace magbench {

struct BodyFrameRecord {
  bool aligned = false;                    // align_to_accelerometer succeeded
  double rotation_error_deg = 0.0;         // angle of polar(W_b,est W_b^-1), aligned
  double heading_rms_deg = 0.0;            // level compass, aligned, no rotation fitted
  double unaligned_heading_rms_deg = 0.0;  // the same for the symmetric magnitude-only fit
  double dip_spread_deg = 0.0;             // std of the gravity-field angle over the samples, aligned
};

// Aligns `fit` (a converged magnitude-only calibration of rec.raw) to rec.accel and scores both forms.
BodyFrameRecord score_body_frame(const Calibration<3>& fit, const Recording& rec);

nlohmann::json body_frame_record_to_json(const BodyFrameRecord& r);
BodyFrameRecord body_frame_record_from_json(const nlohmann::json& j);  // throws on a malformed record

// One (cell, solver) row's body-frame figures, over the trials whose fit converged (the unaligned heading) and
// whose alignment succeeded (the others).
struct BodyFrameFigures {
  int alignment_failures = 0;  // converged fits whose alignment was refused (degenerate attitudes)
  double rotation_rms_deg = 0.0, rotation_p95_deg = 0.0;
  double heading_rms_deg = 0.0, heading_p95_deg = 0.0;                      // aligned
  double unaligned_heading_rms_deg = 0.0, unaligned_heading_p95_deg = 0.0;  // symmetric fit, no alignment
  double dip_spread_rms_deg = 0.0;
};

BodyFrameFigures reduce_body_frame(const std::vector<BodyFrameRecord>& converged);

// The figures' names (result columns, after the others) and values in that order.
const std::vector<std::string>& body_frame_figure_names();
std::vector<double> body_frame_figure_values(const BodyFrameFigures& f);

}  // namespace magbench
