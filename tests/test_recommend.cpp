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

}  // namespace
}  // namespace magbench
