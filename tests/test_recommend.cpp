// The ranking of recommend (quality/recommend.cpp): the recording's held-out spread before the simulated
// heading error. The command itself: tests/test_cli_recommend.cpp.
#include <gtest/gtest.h>

#include "magbench/quality/recommend.hpp"

namespace magbench {
namespace {

// The MPU9250 recording: the sphere had the smallest simulated heading error but the worst held-out
// spread (1.99 % against 1.64 %); ranked by simulated heading alone it was recommended.
TEST(Recommend, TheRecordingsHeldOutSpreadComesBeforeTheSimulatedHeading) {
  Recommendation rec;
  const auto score = [](const char* method, double held_out, double heading, double offset) {
    SolverScore s;
    s.method = method;
    s.converged = true;
    s.held_out_spread = held_out;
    s.heading_rms_deg = heading;
    s.offset_rms = offset;
    return s;
  };
  rec.ranked = {score("sphere", 0.0199, 0.50, 1.0), score("ellipsoid", 0.0166, 0.80, 2.0),
                score("als", 0.0164, 0.75, 1.5), score("ceres", 0.0164, 0.70, 1.4)};
  rank_scores(rec, {});
  EXPECT_EQ(rec.recommended, "als");  // within 10 % of ceres' heading, a single pass
  EXPECT_EQ(rec.ranked.back().method, "sphere");
  EXPECT_FALSE(rec.ranked.back().fits_recording);
  EXPECT_TRUE(rec.ranked.front().fits_recording);
  // Where the sphere fits the recording as well (hard iron only), its heading decides for it.
  rec.ranked = {score("sphere", 0.0165, 0.50, 1.0), score("als", 0.0164, 0.75, 1.5)};
  rank_scores(rec, {});
  EXPECT_EQ(rec.recommended, "sphere");
}

// When inspect finds outliers, robust is recommended among the equals even where a robust loss had the smaller
// simulated offset error (a few trials cannot tell them apart; the outliers experiment can); without outliers
// the offset error decides as before.
TEST(Recommend, WithOutliersRobustIsChosenAmongTheEquals) {
  const auto score = [](const char* method, std::vector<std::string> options, double heading, double offset) {
    SolverScore s;
    s.method = method;
    s.options = std::move(options);
    s.converged = true;
    s.held_out_spread = 0.0100;
    s.heading_rms_deg = heading;
    s.offset_rms = offset;
    return s;
  };
  const std::vector<SolverScore> scores = {score("ceres", {"loss=cauchy"}, 0.100, 0.030),
                                           score("robust", {}, 0.105, 0.031), score("als", {}, 0.400, 0.200)};
  Recommendation with_outliers;
  with_outliers.quality.outliers = 40;
  with_outliers.ranked = scores;
  rank_scores(with_outliers, {});
  EXPECT_EQ(with_outliers.recommended, "robust");
  EXPECT_TRUE(with_outliers.recommended_options.empty());
  EXPECT_NE(with_outliers.reason.find("outliers"), std::string::npos) << with_outliers.reason;
  Recommendation clean;
  clean.ranked = scores;
  rank_scores(clean, {});
  EXPECT_EQ(clean.recommended, "ceres");
  // Not among the equals (a heading error beyond 10 % of the best): not chosen for having the name.
  Recommendation far;
  far.quality.outliers = 40;
  far.ranked = {score("ceres", {"loss=cauchy"}, 0.100, 0.030), score("robust", {}, 0.150, 0.020)};
  rank_scores(far, {});
  EXPECT_EQ(far.recommended, "ceres");
}

}  // namespace
}  // namespace magbench
