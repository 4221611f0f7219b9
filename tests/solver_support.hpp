// Scenarios and comparisons shared by the solver tests.
#pragma once

#include <Eigen/LU>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "magbench/models/calibration.hpp"
#include "magbench/models/cramer_rao.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/solver.hpp"
#include "tests/test_support.hpp"

namespace magbench {

using nlohmann::json;

using testing::contains;

// A truth of the given fit kind: eye (hard iron only), diag (per-axis gains), full (every error term).
inline json sensor_of_kind(FitKind kind, double gain) {
  switch (kind) {
    case FitKind::kOffsetOnly:
      return {{"scale_factors", {gain, gain, gain}}, {"hard_iron", {0.3, -0.2, 0.5}}};
    case FitKind::kDiagonal:
      return {{"scale_factors", {1.3 * gain, 0.8 * gain, 1.1 * gain}}, {"hard_iron", {0.3, -0.2, 0.5}}};
    case FitKind::kFull:
      break;
  }
  return {{"scale_factors", {1.08 * gain, 0.95 * gain, 1.03 * gain}},
          {"nonorthogonality_deg", {1.5, -1.0, 2.0}},
          {"zero_bias", {0.01 * gain, -0.02 * gain, 0.015 * gain}},
          {"hard_iron", {0.3, -0.2, 0.5}},
          {"soft_iron", {{0.05, 0.02, -0.03}, {0.02, -0.04, 0.01}, {-0.03, 0.01, 0.03}}}};
}

inline Recording record(const json& doc) { return simulate(scenario_from_json(doc, "test")); }

// Scale the hard iron (given in units of |B|) to the field.
inline json scenario_doc(FitKind kind, double field, const json& sampling, double gain = 1.0) {
  json sensor = sensor_of_kind(kind, gain);
  for (const char* key : {"hard_iron", "zero_bias"}) {
    if (!sensor.contains(key)) continue;
    for (auto& h : sensor[key]) h = h.get<double>() * field;
  }
  return {{"field", {{"magnitude", field}}}, {"sensor", sensor}, {"sampling", sampling}};
}

// The field of the noisy scenarios, and a full distortion (scenario_doc) under noise sigma with a seed.
inline constexpr double kField = 50.0;
inline json noisy_doc(const json& sampling, double sigma, int seed) {
  json doc = scenario_doc(FitKind::kFull, kField, sampling);
  doc["noise"] = {{"sigma", sigma}};
  doc["seed"] = seed;
  return doc;
}

inline SolverOptions with_field(double field, FitKind kind, std::vector<std::string> opts = {}) {
  SolverOptions o;
  o.field_norm = field;
  o.fit_kind = kind;
  o.method_options = std::move(opts);
  return o;
}

inline double relative_offset_error(const Calibration<3>& est, const Truth& truth) {
  const double raw_radius = truth.field_norm() * std::cbrt(std::abs(truth.distortion_matrix.determinant()));
  return (est.offset - truth.offset).norm() / raw_radius;
}

inline double relative_metric_error(const Matrix3& est, const Matrix3& truth) {
  return (est - truth).norm() / truth.norm();
}

// Each of the 9 identifiable parameters (models/cramer_rao.hpp: W upper triangular, W11 W12 W13 W22 W23 W33,
// then the offset) of `estimate` within `k` standard deviations of the Cramer-Rao bound for noise `sigma` on
// the recording's own directions: an efficient, unbiased solver misses one with probability 2 Phi(-k) each.
inline void expect_within_cramer_rao(const Calibration<3>& estimate, const Recording& rec, double sigma, double k) {
  const Calibration<3> truth = rec.truth.calibration();
  const Samples<3> noise_free = (rec.truth.distortion_matrix * rec.body_field).colwise() + rec.truth.offset;
  const CramerRaoBound bound = cramer_rao_bound(truth, noise_free, sigma);
  ASSERT_TRUE(bound.valid);
  const Matrix3 w = to_canonical<3>(estimate, CanonicalForm::kUpperTriangular).compensation_matrix;
  const Matrix3 w_true = to_canonical<3>(truth, CanonicalForm::kUpperTriangular).compensation_matrix;
  const int rows[6] = {0, 0, 0, 1, 1, 2}, cols[6] = {0, 1, 2, 1, 2, 2};
  for (int p = 0; p < 9; ++p) {
    const double error =
        p < 6 ? w(rows[p], cols[p]) - w_true(rows[p], cols[p]) : estimate.offset(p - 6) - truth.offset(p - 6);
    EXPECT_LT(std::abs(error), k * std::sqrt(bound.covariance(p, p))) << "parameter " << p;
  }
}

}  // namespace magbench
