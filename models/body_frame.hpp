// Scores of a calibration aligned to the accelerometer (docs/alignment.md section 7), against the body-frame
// truth: no best-fit rotation is taken, since a product's compass does not get one.
#pragma once

#include "magbench/models/metrics.hpp"

namespace magbench {

struct BodyFrameMetrics {
  double rotation_error_deg = 0.0;     // angle of polar(W_est W_b^-1)
  double heading_rms_error_deg = 0.0;  // level compass, kMetricHeadings headings, no best-fit rotation
  double heading_max_error_deg = 0.0;
};

// Throws std::invalid_argument when the truth has no alignment (not an IMU scenario) or the estimate is singular.
BodyFrameMetrics evaluate_body_frame(const Calibration<3>& estimate, const Truth& truth);

}  // namespace magbench
