// Experiments with an IMU (compare/body_frame_trials.hpp): each converged fit aligned to the accelerometer and
// scored in the body frame, in columns that only such experiments have.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "magbench/compare/experiment.hpp"

namespace magbench {
namespace {

using nlohmann::json;

json experiment_doc(bool imu) {
  json scenario = {{"field", {{"magnitude", 50.0}, {"inclination_deg", 60.0}}},
                   {"sensor", {{"scale_factors", {1.05, 0.96, 1.02}}, {"hard_iron", {10.0, -5.0, 8.0}}}},
                   {"noise", {{"sigma", 0.05}}},
                   {"sampling", {{"pattern", "tumble"}, {"samples", 600}}}};
  json doc = {{"scenario", scenario}, {"solvers", json::array({{{"method", "ml"}}})}, {"trials", 3}, {"seed", 5}};
  if (imu) {
    doc["scenario"]["imu"] = {{"accel_noise", 0.02}};
    doc["grid"] = json::array({{{"path", "imu.misalignment_deg"}, {"values", {{0.0, 0.0, 0.0}, {6.0, -4.0, 10.0}}}}});
  }
  return doc;
}

TEST(AlignmentExperiment, ScoresTheBodyFrameWithAndWithoutAlignment) {
  const Experiment e = experiment_from_json(experiment_doc(true), "alignment.json", ".");
  const std::vector<ComparisonRow> rows = run_comparison(e, {0, 2, 1, 1, {}});
  ASSERT_EQ(rows.size(), 2u);
  for (const ComparisonRow& r : rows) {
    ASSERT_TRUE(r.body_frame.has_value());
    EXPECT_EQ(r.failures, 0);
    EXPECT_EQ(r.body_frame->alignment_failures, 0);
    EXPECT_LT(r.body_frame->rotation_rms_deg, 0.1);
    EXPECT_LT(r.body_frame->heading_rms_deg, 0.1);
    EXPECT_GT(r.body_frame->dip_spread_rms_deg, 0.0);
  }
  // The 12.5-degree mount is (nearly) all heading error without alignment, and none with it.
  EXPECT_GT(rows[1].body_frame->unaligned_heading_rms_deg, 10.0);
  EXPECT_GT(rows[1].body_frame->unaligned_heading_rms_deg, 100.0 * rows[1].body_frame->heading_rms_deg);
  const std::string csv = comparison_csv(rows);
  EXPECT_NE(csv.substr(0, csv.find('\n'))
                .find(",residual_rms,alignment_failures,body_rotation_rms_deg,body_rotation_p95_deg,"
                      "body_heading_rms_deg,body_heading_p95_deg,unaligned_heading_rms_deg,"
                      "unaligned_heading_p95_deg,body_dip_spread_rms_deg"),
            std::string::npos)
      << csv;
  EXPECT_EQ(comparison_json("a", "", rows)["rows"][1]["unaligned_heading_rms_deg"].get<double>(),
            rows[1].body_frame->unaligned_heading_rms_deg);
  EXPECT_NE(comparison_markdown("a", "", rows).find("| heading unaligned (deg) |"), std::string::npos);
  // Shards carry the body-frame records: merged, the same rows.
  std::vector<TrialResults> shards;
  for (int i = 1; i <= 2; ++i)
    shards.push_back(trials_from_json(json::parse(trials_to_json(run_trials(e, {0, 1, i, 2, {}})).dump()), "shard"));
  EXPECT_EQ(comparison_csv(reduce_trials(merge_trials(shards, {"a", "b"}))), csv);
}

TEST(AlignmentExperiment, ExperimentsWithoutAnImuHaveNoBodyFrameColumns) {
  const Experiment e = experiment_from_json(experiment_doc(false), "plain.json", ".");
  const std::vector<ComparisonRow> rows = run_comparison(e, {0, 1, 1, 1, {}});
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_FALSE(rows[0].body_frame.has_value());
  const std::string csv = comparison_csv(rows);
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "solver,trials,failures,median_iterations,offset_rms,offset_p95,shape_rms,shape_p95,magnitude_rms,"
            "magnitude_p95,heading_rms_deg,heading_p95_deg,offset_over_bound,shape_over_bound,magnitude_over_bound,"
            "residual_rms");
  EXPECT_FALSE(comparison_json("p", "", rows)["rows"][0].contains("body_heading_rms_deg"));
  EXPECT_EQ(comparison_markdown("p", "", rows).find("body frame"), std::string::npos);
  EXPECT_EQ(trials_to_json(run_trials(e, {0, 1, 1, 1, {}}))["items"][0]["solvers"][0].size(), 8u);
}

}  // namespace
}  // namespace magbench
