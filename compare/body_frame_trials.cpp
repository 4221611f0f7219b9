#include "magbench/compare/body_frame_trials.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "magbench/alignment/estimator.hpp"
#include "magbench/models/body_frame.hpp"
#include "magbench/models/statistics.hpp"

namespace magbench {
namespace {

double rms_of(const std::vector<double>& values) {
  double sum = 0.0;
  for (const double v : values) sum += v * v;
  return values.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(values.size()));
}

}  // namespace

BodyFrameRecord score_body_frame(const Calibration<3>& fit, const Recording& rec) {
  BodyFrameRecord r;
  // Without --accel, calibrate ships the symmetric form: its mount error is the whole misalignment.
  r.unaligned_heading_rms_deg =
      evaluate_body_frame(to_canonical(fit, CanonicalForm::kSymmetric), rec.truth).heading_rms_error_deg;
  // The gyroscope is not given: the simulated head turns about its centre, so no sample accelerates, and the
  // rate threshold of AlignmentOptions would drop none at the experiments' rates.
  const AlignmentSummary aligned = align_to_accelerometer(fit, rec.raw, rec.accel, nullptr, AlignmentOptions{});
  if (!aligned.ok) return r;
  const BodyFrameMetrics m = evaluate_body_frame(aligned.calibration, rec.truth);
  r.aligned = true;
  r.rotation_error_deg = m.rotation_error_deg;
  r.heading_rms_deg = m.heading_rms_error_deg;
  r.dip_spread_deg = aligned.dip_spread_deg;
  return r;
}

nlohmann::json body_frame_record_to_json(const BodyFrameRecord& r) {
  return {r.aligned, r.rotation_error_deg, r.heading_rms_deg, r.unaligned_heading_rms_deg, r.dip_spread_deg};
}

BodyFrameRecord body_frame_record_from_json(const nlohmann::json& j) {
  if (!j.is_array() || j.size() != 5) throw std::invalid_argument("a body-frame record is 5 values");
  BodyFrameRecord r;
  r.aligned = j.at(0).get<bool>();
  r.rotation_error_deg = j.at(1).get<double>();
  r.heading_rms_deg = j.at(2).get<double>();
  r.unaligned_heading_rms_deg = j.at(3).get<double>();
  r.dip_spread_deg = j.at(4).get<double>();
  return r;
}

BodyFrameFigures reduce_body_frame(const std::vector<BodyFrameRecord>& converged) {
  BodyFrameFigures f;
  std::vector<double> rotation, heading, unaligned, dip;
  for (const BodyFrameRecord& r : converged) {
    unaligned.push_back(r.unaligned_heading_rms_deg);
    if (!r.aligned) {
      ++f.alignment_failures;
      continue;
    }
    rotation.push_back(r.rotation_error_deg);
    heading.push_back(r.heading_rms_deg);
    dip.push_back(r.dip_spread_deg);
  }
  f.rotation_rms_deg = rms_of(rotation);
  f.rotation_p95_deg = percentile95(rotation);
  f.heading_rms_deg = rms_of(heading);
  f.heading_p95_deg = percentile95(heading);
  f.unaligned_heading_rms_deg = rms_of(unaligned);
  f.unaligned_heading_p95_deg = percentile95(unaligned);
  f.dip_spread_rms_deg = rms_of(dip);
  return f;
}

const std::vector<std::string>& body_frame_figure_names() {
  static const std::vector<std::string> names = {
      "alignment_failures",   "body_rotation_rms_deg",     "body_rotation_p95_deg",     "body_heading_rms_deg",
      "body_heading_p95_deg", "unaligned_heading_rms_deg", "unaligned_heading_p95_deg", "body_dip_spread_rms_deg"};
  return names;
}

std::vector<double> body_frame_figure_values(const BodyFrameFigures& f) {
  return {static_cast<double>(f.alignment_failures),
          f.rotation_rms_deg,
          f.rotation_p95_deg,
          f.heading_rms_deg,
          f.heading_p95_deg,
          f.unaligned_heading_rms_deg,
          f.unaligned_heading_p95_deg,
          f.dip_spread_rms_deg};
}

}  // namespace magbench
