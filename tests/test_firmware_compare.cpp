// Issue 13 section 3 on the command line: `recommend --units` ranks the firmware emulations with the other
// solvers, and `--firmware NAME` says what that firmware's calibrator gets on the recording against the
// recommended solver; both refuse what they cannot answer.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::contains;
using testing::run_magbench;
using testing::RunResult;
using testing::ScratchDir;
using testing::shell_quoted;

// testing::kAccMag, a real recording in gauss (tests/data/PROVENANCE.md): the firmware emulations convert it
// into their units.
using testing::kAccMag;

TEST(FirmwareCompare, RecommendWithUnitsRanksTheFirmwareAndComparesTheNamedOne) {
  ScratchDir dir;
  const RunResult r =
      run_magbench(dir, "recommend --json --trials 3 --units G --firmware px4 " + shell_quoted(kAccMag));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  std::set<std::string> ranked;
  json px4, recommended;
  for (const json& row : out["ranked"]) {
    ranked.insert(row["method"].get<std::string>());
    if (row["method"] == "px4") px4 = row;
    if (row["method"] == out["recommended"] && row["options"] == out["recommended_options"]) recommended = row;
  }
  for (const char* firmware : {"ardupilot", "px4", "motioncal"}) EXPECT_TRUE(ranked.count(firmware)) << firmware;
  ASSERT_TRUE(px4.is_object() && recommended.is_object()) << r.out;
  // The next command carries the units, without which a firmware emulation would be refused.
  EXPECT_TRUE(contains(out["command"].get<std::string>(), "--units G")) << out["command"];
  const json& f = out["firmware"];
  EXPECT_EQ(f["method"], "px4");
  ASSERT_EQ(f["converged"], px4["converged"]);
  ASSERT_TRUE(f["converged"].get<bool>()) << f.dump();
  // The comparison is the ranking's own rows: px4's figures over the recommended solver's.
  EXPECT_DOUBLE_EQ(f["held_out_spread"].get<double>(), px4["held_out_spread"].get<double>());
  EXPECT_DOUBLE_EQ(f["heading_ratio"].get<double>(),
                   px4["heading_rms_deg"].get<double>() / recommended["heading_rms_deg"].get<double>());
  EXPECT_DOUBLE_EQ(f["held_out_ratio"].get<double>(),
                   px4["held_out_spread"].get<double>() / recommended["held_out_spread"].get<double>());
  // PX4's fit on every sample of a full tumble is an ellipsoid fit as good as the recommended one.
  EXPECT_LT(f["held_out_ratio"].get<double>(), 1.1);

  const RunResult text = run_magbench(dir, "recommend --trials 3 --units G --firmware px4 " + shell_quoted(kAccMag));
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_TRUE(contains(text.out, "firmware: px4 gets a held-out spread of")) << text.out;
}

// Without --field an emulation's calibration is the firmware's own (W's scale is what the device outputs):
// the JSON's offset, matrix and field are its firmware object's numbers, converted from its units to the
// data's (gauss here: 1000 mG and 100 uT to the gauss).
TEST(FirmwareCompare, WithoutAFieldEachEmulationReportsTheFirmwaresOwnCalibration) {
  ScratchDir dir;
  const auto symmetric = [](const json& diag, const json& offdiag) {
    return json::array({json::array({diag[0], offdiag[0], offdiag[1]}), json::array({offdiag[0], diag[1], offdiag[2]}),
                        json::array({offdiag[1], offdiag[2], diag[2]})});
  };
  for (const char* method : {"ardupilot", "px4", "motioncal"}) {
    const RunResult r = run_magbench(
        dir, std::string("calibrate --quiet --no-accel --units G --method ") + method + " " + shell_quoted(kAccMag));
    ASSERT_EQ(r.exit_code, 0) << method << "\n" << r.err;
    const json out = json::parse(r.out), f = json::parse(r.out)["firmware"];
    json offset, matrix;
    double field = 0.0, per_gauss = 1.0;
    if (std::string(method) == "ardupilot") {
      per_gauss = 1000.0;
      for (const json& o : f["ofs"]) offset.push_back(-o.get<double>());
      matrix = symmetric(f["diag"], f["offdiag"]);
      field = f["radius"].get<double>();
    } else if (std::string(method) == "px4") {
      offset = f["offsets"];
      matrix = symmetric(f["scales"], f["offdiagonals"]);
      field = f["radius"].get<double>();
    } else {
      per_gauss = 100.0;
      offset = f["V"];
      matrix = f["invW"];
      field = f["B"].get<double>();
    }
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(out["offset"][i].get<double>(), offset[i].get<double>() / per_gauss, 1e-12) << method;
      for (int j = 0; j < 3; ++j) {
        EXPECT_NEAR(out["matrix"][i][j].get<double>(), matrix[i][j].get<double>(), 1e-12) << method << " W" << i << j;
      }
    }
    EXPECT_NEAR(out["field"].get<double>(), field / per_gauss, 1e-12) << method;
  }
}

TEST(FirmwareCompare, WithoutUnitsTheFirmwareIsNotRankedAndCannotBeNamed) {
  ScratchDir dir;
  const RunResult plain = run_magbench(dir, "recommend --json --trials 2 " + shell_quoted(kAccMag));
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  const json ranking = json::parse(plain.out);  // named: a range-for over a temporary's member would dangle
  for (const json& row : ranking["ranked"]) {
    EXPECT_NE(row["method"], "ardupilot");
    EXPECT_NE(row["method"], "motioncal");
  }
  for (const auto& [args, part] : {std::pair<std::string, std::string>{"--firmware px4", "needs the data's units"},
                                   {"--units G --firmware als", "expected a firmware emulation"},
                                   {"--units G --firmware px4 --planar", "no 2-D form"},
                                   {"--units furlongs", "--units 'furlongs'"}}) {
    const RunResult r = run_magbench(dir, "recommend " + args + " " + shell_quoted(kAccMag));
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << args;
    EXPECT_TRUE(contains(r.err, part)) << args << "\n" << r.err;
  }
}

}  // namespace
}  // namespace magbench
