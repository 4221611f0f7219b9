// The simulator (simulate/simulator.cpp): noise, sampling patterns, tumbles, disturbances, quantisation and
// saturation, and the same bytes for the same seed.
#include <gtest/gtest.h>

#include <cmath>

#include "magbench/io/csv.hpp"
#include "magbench/simulate/random.hpp"
#include "magbench/simulate/simulator.hpp"

namespace magbench {
namespace {

Scenario scenario_of(const nlohmann::json& document) { return scenario_from_json(document, "test"); }

TEST(Simulator, NoiseStandardDeviationMatches) {
  const int n = 20000;
  const double sigma = 0.2;
  const Scenario s = scenario_of({{"noise", {{"sigma", sigma}}}, {"sampling", {{"samples", n}}}});
  const Recording rec = simulate(s);
  const Samples<3> noise = rec.raw - rec.truth.noise_free_readings(rec.body_field);
  for (int j = 0; j < 3; ++j) {
    const double sd = std::sqrt(noise.row(j).squaredNorm() / n);
    EXPECT_NEAR(sd, sigma, 5.0 * sigma / std::sqrt(2.0 * n)) << "axis " << j;
  }
}

TEST(Simulator, UniformPatternCoversTheSphereEvenly) {
  const int n = 30000;
  const Recording rec = simulate(scenario_of({{"sampling", {{"samples", n}}}}));
  const Samples<3> u = rec.body_field.colwise().normalized();
  // Mean of a uniform unit vector: 0, each coordinate variance 1/3; second moments 1/3 with sd ~ sqrt(4/45/n).
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(u.row(j).mean(), 0.0, 5.0 / std::sqrt(3.0 * n));
  const Matrix3 second = u * u.transpose() / n;
  EXPECT_LT((second - Matrix3::Identity() / 3.0).cwiseAbs().maxCoeff(), 5.0 * std::sqrt(4.0 / 45.0 / n));
  // Every octant hit about n/8 times (binomial sd).
  int octant[8] = {};
  for (int i = 0; i < n; ++i) octant[(u(0, i) > 0) + 2 * (u(1, i) > 0) + 4 * (u(2, i) > 0)]++;
  for (int k : octant) EXPECT_NEAR(k, n / 8.0, 5.0 * std::sqrt(n * (1.0 / 8) * (7.0 / 8)));
}

TEST(Simulator, CapStaysInsideItsHalfAngle) {
  const int n = 20000;
  const double half = 45.0;
  const Vector3 axis = Vector3(1.0, 1.0, 0.0).normalized();
  const Recording rec = simulate(scenario_of(
      {{"sampling", {{"pattern", "cap"}, {"samples", n}, {"cap_half_angle_deg", half}, {"cap_axis", {1, 1, 0}}}}}));
  const Samples<3> directions = rec.body_field.colwise().normalized();
  const Eigen::RowVectorXd cosine = axis.transpose() * directions;
  EXPECT_GE(cosine.minCoeff(), std::cos(deg_to_rad(half)) - 1e-12);
  // cos(theta) is uniform on [cos(half), 1]: mean and spread of a uniform variable.
  const double lo = std::cos(deg_to_rad(half));
  const double width = 1.0 - lo;
  EXPECT_NEAR(cosine.mean(), (1.0 + lo) / 2.0, 5.0 * width / std::sqrt(12.0 * n));
  EXPECT_GT(cosine.maxCoeff(), 1.0 - width * 0.01);
}

TEST(Simulator, PlanarRotationKeepsTheVerticalAndObeysTheTwoDimensionalModel) {
  const Scenario s = scenario_of(
      {{"sensor",
        {{"scale_factors", {1.1, 0.9, 1.05}}, {"nonorthogonality_deg", {1, 2, -1.5}}, {"hard_iron", {5, -3, 8}}}},
       {"sampling", {{"pattern", "planar"}, {"samples", 2000}}}});
  const Recording rec = simulate(s);
  EXPECT_LT((rec.body_field.row(2).array() - s.field_vector(2)).abs().maxCoeff(), 1e-12);
  const Calibration<2> planar = rec.truth.planar_calibration();
  const Samples<2> horizontal = rec.raw.topRows<2>();
  const Eigen::ArrayXd magnitude = planar.apply(horizontal).colwise().norm().array();
  EXPECT_LT((magnitude - s.field_vector.head<2>().norm()).abs().maxCoeff(), 1e-10);
  // Headings uniform: the mean horizontal unit vector is near zero.
  const Samples<2> h = rec.body_field.topRows<2>().colwise().normalized();
  EXPECT_LT(h.rowwise().mean().norm(), 5.0 / std::sqrt(2000.0));
}

TEST(Simulator, TiltWobbleStaysWithinItsBound) {
  const double wobble = 10.0;
  const Scenario s =
      scenario_of({{"sampling", {{"pattern", "planar"}, {"samples", 5000}, {"tilt_wobble_deg", wobble}}}});
  const Recording rec = simulate(s);
  // The angle between the body vertical field component and the world's, at most the combined tilt.
  const double b = s.field_norm();
  const double vertical = s.field_vector(2) / b;
  double widest = 0.0;
  for (Eigen::Index i = 0; i < rec.body_field.cols(); ++i) {
    widest = std::max(widest, std::abs(std::asin(rec.body_field(2, i) / b) - std::asin(vertical)));
  }
  const double max_tilt = std::acos(std::cos(deg_to_rad(wobble)) * std::cos(deg_to_rad(wobble)));
  EXPECT_LE(widest, max_tilt + 1e-12);
  EXPECT_GT(widest, 0.5 * deg_to_rad(wobble));
}

TEST(Simulator, TumbleIsSmoothAndEventuallyCoversTheSphere) {
  const double rate_hz = 50.0, rate_dps = 120.0;
  const Scenario s = scenario_of(
      {{"sampling",
        {{"pattern", "tumble"}, {"samples", 20000}, {"sample_rate_hz", rate_hz}, {"angular_rate_dps", rate_dps}}}});
  const Recording rec = simulate(s);
  ASSERT_EQ(rec.time_s.size(), 20000u);
  EXPECT_DOUBLE_EQ(rec.time_s[1] - rec.time_s[0], 1.0 / rate_hz);
  const Samples<3> u = rec.body_field.colwise().normalized();
  double largest_step = 0.0;
  for (Eigen::Index i = 1; i < u.cols(); ++i) {
    largest_step = std::max(largest_step, std::acos(std::min(1.0, u.col(i).dot(u.col(i - 1)))));
  }
  // Consecutive samples close: a step is the rotation over 1/50 s, far below a 6-sigma rate burst.
  EXPECT_LT(rad_to_deg(largest_step), 6.0 * rate_dps / rate_hz);
  int octant[8] = {};
  for (Eigen::Index i = 0; i < u.cols(); ++i) octant[(u(0, i) > 0) + 2 * (u(1, i) > 0) + 4 * (u(2, i) > 0)]++;
  for (int k : octant) EXPECT_GT(k, 20000 / 8 / 4) << "an octant the tumble barely visited";
}

TEST(Simulator, DisturbanceFallsOffAsADipole) {
  const auto truth_at = [](double distance_cm) {
    return scenario_of({{"disturbance", {{"object", "A"}, {"distance_cm", distance_cm}}}}).effective_sensor();
  };
  const Scenario a = scenario_of({{"disturbance", {{"object", "A"}}}});
  const double r = a.disturbance.radius_cm;
  const SensorErrorModel near = truth_at(0.0), mid = truth_at(r), far = truth_at(3.0 * r);
  // (r / (r + d))^3: 1 at contact, 1/8 at d = r, 1/64 at d = 3r.
  EXPECT_NEAR(mid.hard_iron.norm() / near.hard_iron.norm(), 1.0 / 8.0, 1e-12);
  EXPECT_NEAR(far.hard_iron.norm() / near.hard_iron.norm(), 1.0 / 64.0, 1e-12);
  EXPECT_NEAR(mid.soft_iron.norm() / near.soft_iron.norm(), 1.0 / 8.0, 1e-12);
  EXPECT_NEAR(near.hard_iron.norm(), a.field_norm() * a.disturbance.remanent_at_contact.norm(), 1e-12);
  // The induced dipole stretches along the object's direction and squeezes across it.
  EXPECT_GT(near.soft_iron(2, 2), 0.0);
  EXPECT_LT(near.soft_iron(0, 0), 0.0);
  EXPECT_EQ(scenario_of(nlohmann::json::object()).effective_sensor().hard_iron, Vector3::Zero());
}

TEST(Simulator, QuantisationSaturationAndOutliers) {
  const double step = 0.25;
  const Scenario s = scenario_of(
      {{"noise", {{"sigma", 0.1}, {"quantisation_step", step}, {"saturation", 40.0}, {"outlier_fraction", 0.05}}},
       {"sampling", {{"samples", 2000}}}});
  const Recording rec = simulate(s);
  for (Eigen::Index i = 0; i < rec.raw.cols(); ++i) {
    for (int j = 0; j < 3; ++j) {
      const double x = rec.raw(j, i);
      EXPECT_LE(std::abs(x), 40.0);
      if (std::abs(x) < 40.0) {
        EXPECT_DOUBLE_EQ(std::remainder(x, step), 0.0);
      }
    }
  }
  EXPECT_EQ(rec.outlier_indices.size(), 100u);
  EXPECT_EQ(s.outlier_min, 1.0);          // 10 sigma
  EXPECT_DOUBLE_EQ(s.outlier_max, 25.0);  // half the field
}

TEST(Simulator, SameSeedSameBytesOtherSeedOtherBytes) {
  const nlohmann::json doc = {{"noise", {{"sigma", 0.05}, {"outlier_fraction", 0.1}}},
                              {"sampling", {{"pattern", "tumble"}, {"samples", 500}}}};
  const std::string first = format_csv({"x", "y", "z"}, simulate(scenario_of(doc)).raw);
  const std::string second = format_csv({"x", "y", "z"}, simulate(scenario_of(doc)).raw);
  EXPECT_EQ(first, second);
  nlohmann::json other = doc;
  other["seed"] = 2;
  EXPECT_NE(first, format_csv({"x", "y", "z"}, simulate(scenario_of(other)).raw));
}

}  // namespace
}  // namespace magbench
