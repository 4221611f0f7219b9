// Experiments over the user's own recordings (compare/recordings.hpp, docs/recordings.md): the held-out
// spread is the fold definition's (even and odd rows after repeats collapse), the ranking across recordings,
// strict parsing, a folder's recordings in name order, and the same bytes whatever the thread count or sharding.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <vector>

#include "magbench/compare/recordings.hpp"
#include "magbench/models/types.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::read_text;
using testing::run_magbench;
using testing::ScratchDir;
using testing::shell_quoted;
using testing::write_text;

const std::string kPx4 = std::string(MAGBENCH_SOURCE_DIR) + "/tests/data/px4/mag_calibration_test_data.csv";

// `count` directions spread over the sphere (a Fibonacci lattice), scaled to `radius` about `centre`.
std::vector<Eigen::Vector3d> sphere_points(const Eigen::Vector3d& centre, double radius, int count, double twist) {
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < count; ++k) {
    const double z = 1.0 - (2.0 * k + 1.0) / count;
    const double azimuth = 2.399963229728653 * k + twist;
    const double r = std::sqrt(1.0 - z * z);
    points.push_back(centre + radius * Eigen::Vector3d(r * std::cos(azimuth), r * std::sin(azimuth), z));
  }
  return points;
}

// Sample standard deviation over mean of |p - centre|: the held-out spread of a fit that found `centre`.
double spread_about(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& centre) {
  double mean = 0.0;
  for (const auto& p : points) mean += (p - centre).norm();
  mean /= static_cast<double>(points.size());
  double sum = 0.0;
  for (const auto& p : points) sum += std::pow((p - centre).norm() - mean, 2);
  return std::sqrt(sum / static_cast<double>(points.size() - 1)) / mean;
}

std::vector<RecordingRow> run(const json& doc, const std::string& dir, int threads = 1) {
  const RecordingsExperiment e = recordings_experiment_from_json(doc, dir + "/experiment.json", dir);
  return reduce_recording_trials(run_recording_trials(e, {0, threads, 1, 1, {}}));
}

TEST(RecordingsExperiment, TwoFoldsAreTheEvenAndOddRowsAfterRepeatsCollapse) {
  // Even rows on one exact sphere, odd rows on another: fitted on one fold, a sphere or ellipsoid fit finds
  // its sphere exactly, and the other fold's spread about that centre is known without the code under test.
  // A repeated row after each of the first rows shifts every later index unless repeats collapse first.
  const Eigen::Vector3d centre_a(10.0, -5.0, 3.0), centre_b(13.0, -3.0, 1.0);
  const auto a = sphere_points(centre_a, 40.0, 40, 0.0), b = sphere_points(centre_b, 43.0, 40, 0.7);
  std::string csv = "mx,my,mz\n";
  for (std::size_t k = 0; k < a.size(); ++k) {
    for (const auto* p : {&a[k], &b[k]}) {
      const std::string row = fmt::format("{:.17g},{:.17g},{:.17g}\n", (*p)(0), (*p)(1), (*p)(2));
      csv += row;
      if (k < 5) csv += row;  // sample-and-hold
    }
  }
  ScratchDir dir;
  write_text(dir / "spheres.csv", csv);
  const json doc = {{"recordings", {{{"file", "spheres.csv"}}}},
                    {"solvers", {{{"method", "sphere"}}, {{"method", "ellipsoid"}}}},
                    {"folds", 2}};
  const double expected = 0.5 * (spread_about(a, centre_b) + spread_about(b, centre_a));
  ASSERT_GT(expected, 1e-3);  // the two spheres differ: a wrong fold split would show
  const auto rows = run(doc, dir.path().string());
  ASSERT_EQ(rows.size(), 2u);
  for (const auto& r : rows) {
    EXPECT_EQ(r.recording, "spheres");
    EXPECT_EQ(r.failures, 0) << r.solver;
    EXPECT_NEAR(r.heldout_spread, expected, 1e-9 * expected) << r.solver;
    EXPECT_FALSE(r.dip_spread_deg.has_value());
  }
}

TEST(RecordingsExperiment, FoldsInterleaveTheRows) {
  EXPECT_EQ(fold_indices(7, 3, 1, true), (std::vector<Eigen::Index>{1, 4}));
  EXPECT_EQ(fold_indices(7, 3, 1, false), (std::vector<Eigen::Index>{0, 2, 3, 5, 6}));
}

TEST(RecordingsExperiment, DipSpreadIsTheAngleSpreadOfTheSamplesAtRest) {
  // Gravity along z; the field alternately 60 and 62 degrees from it: sample std sqrt(10 / 9) over 10.
  // An eleventh sample under 1.2 g (accelerating) at 90 degrees is left out.
  Samples<3> magnetometer(3, 11), accelerometer(3, 11);
  for (int k = 0; k < 11; ++k) {
    const double theta = deg_to_rad(k == 10 ? 90.0 : (k % 2 == 0 ? 60.0 : 62.0)), phi = 0.6 * k;
    magnetometer.col(k) =
        50.0 * Vector3(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
    accelerometer.col(k) = Vector3(0.0, 0.0, k == 10 ? 1.2 : 1.0);
  }
  EXPECT_NEAR(heldout_dip_spread_deg(Calibration<3>{}, magnetometer, accelerometer), std::sqrt(10.0 / 9.0), 1e-12);
}

// Items made by hand: the ranking's rules without a solver.
RecordingTrials hand_made_trials() {
  RecordingTrials t;
  t.experiment = "hand";
  t.recordings = {"r1", "r2"};
  t.has_accel = {false, false};
  t.solvers = {"a", "b", "c", "d"};
  t.folds = 2;
  const auto record = [](bool converged, double spread) {
    return json{{"converged", converged},
                {"iterations", 1},
                {"time_s", 0.0},
                {"spread", converged ? json(spread) : json()},
                {"dip", nullptr}};
  };
  // r1: a 1 %, b 2 %, c fails one fold. r2: a 3 %, b 2 % (and 2 %), c 2 %. d fails every fold.
  const json d = record(false, 0);
  t.items = {{{"solvers", {record(true, 0.01), record(true, 0.02), record(false, 0), d}}},
             {{"solvers", {record(true, 0.01), record(true, 0.02), record(true, 0.001), d}}},
             {{"solvers", {record(true, 0.03), record(true, 0.02), record(true, 0.02), d}}},
             {{"solvers", {record(true, 0.03), record(true, 0.02), record(true, 0.02), d}}}};
  return t;
}

TEST(RecordingsExperiment, RanksAndWorstRatiosAcrossRecordings) {
  const RecordingTrials t = hand_made_trials();
  const auto rows = reduce_recording_trials(t);
  ASSERT_EQ(rows.size(), 8u);
  // r1: c failed a fold, so it ranks below a and b despite its one tiny spread; d failed more.
  EXPECT_EQ(rows[0].rank, 1.0);
  EXPECT_EQ(rows[1].rank, 2.0);
  EXPECT_EQ(rows[2].rank, 3.0);
  EXPECT_EQ(rows[2].failures, 1);
  EXPECT_EQ(rows[3].rank, 4.0);
  EXPECT_EQ(rows[3].failures, 2);
  EXPECT_DOUBLE_EQ(rows[1].ratio_to_best, 2.0);
  // r2: b and c tie for the best and share ranks 1 and 2.
  EXPECT_EQ(rows[4].rank, 3.0);
  EXPECT_EQ(rows[5].rank, 1.5);
  EXPECT_EQ(rows[6].rank, 1.5);
  EXPECT_DOUBLE_EQ(rows[4].ratio_to_best, 1.5);
  const json out = recordings_json(t, rows);
  EXPECT_TRUE(out["rows"][3]["heldout_spread"].is_null());  // no fold converged: no spread, not 0
  const json& ranking = out["ranking"];
  ASSERT_EQ(ranking.size(), 4u);
  // Median ranks: a (1, 3) -> 2, b (2, 1.5) -> 1.75, c (3, 1.5) -> 2.25.
  EXPECT_EQ(ranking[0]["solver"], "b");
  EXPECT_DOUBLE_EQ(ranking[0]["median_rank"].get<double>(), 1.75);
  EXPECT_DOUBLE_EQ(ranking[0]["worst_ratio"].get<double>(), 2.0);
  EXPECT_EQ(ranking[0]["worst_recording"], "r1");
  EXPECT_EQ(ranking[1]["solver"], "a");
  EXPECT_DOUBLE_EQ(ranking[1]["worst_ratio"].get<double>(), 1.5);
  EXPECT_EQ(ranking[2]["solver"], "c");
  EXPECT_TRUE(ranking[2]["worst_ratio"].is_null());  // failed on a fold of r1
  EXPECT_EQ(ranking[2]["failures"], 1);
  EXPECT_EQ(ranking[3]["solver"], "d");
  EXPECT_DOUBLE_EQ(ranking[3]["median_rank"].get<double>(), 4.0);
  const std::string csv = recordings_csv(rows);
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "recording,solver,folds,failures,heldout_spread,dip_spread_deg,median_iterations,rank,ratio_to_best");
  EXPECT_NE(csv.find("\nr1,b,2,0,0.02,,1,2,2\n"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\nr1,d,2,2,,,0,4,0\n"), std::string::npos) << csv;
}

TEST(RecordingsExperiment, AFolderIsItsCsvFilesInNameOrder) {
  ScratchDir dir;
  std::filesystem::create_directories(dir / "logs" / "nested.csv");  // a folder, not a recording
  const std::string px4 = read_text(kPx4);
  for (const char* name : {"unit_10.csv", "unit_07.csv", "Unit_99.csv"}) write_text(dir / "logs" / name, px4);
  write_text(dir / "logs" / "notes.txt", "not a recording\n");
  const json doc = {{"recordings", {{"folder", "logs/"}, {"columns", "mx,my,mz"}, {"units", "G"}}}, {"solvers", "all"}};
  const RecordingsExperiment e = recordings_experiment_from_json(doc, (dir / "e.json").string(), dir.path().string());
  ASSERT_EQ(e.recordings.size(), 3u);
  EXPECT_EQ(e.recordings[0].name, "Unit_99");  // byte order: upper case first
  EXPECT_EQ(e.recordings[1].name, "unit_07");
  EXPECT_EQ(e.recordings[2].name, "unit_10");
  EXPECT_EQ(e.recordings[1].units, "G");
  EXPECT_EQ(e.recordings[1].columns, (std::vector<std::string>{"mx", "my", "mz"}));
  // Every recording has units: "all" includes the firmware emulations, which work in their own.
  bool firmware = false;
  for (const auto& s : e.solvers) firmware = firmware || s.method == "ardupilot";
  EXPECT_TRUE(firmware);
}

TEST(RecordingsExperiment, AllLeavesOutFirmwareWithoutUnits) {
  const json doc = {{"recordings", {{{"file", kPx4}, {"columns", "mx,my,mz"}}}}, {"solvers", "all"}};
  const RecordingsExperiment e = recordings_experiment_from_json(doc, "e.json", "/");
  ASSERT_FALSE(e.solvers.empty());
  for (const auto& s : e.solvers) EXPECT_NE(s.method, "ardupilot");
}

// A refusal: exit 2, one message naming the experiment file and `key`, nothing on stdout, no output folder.
void expect_refused(const std::string& experiment_text, const std::string& key) {
  ScratchDir dir;
  write_text(dir / "mine.json", experiment_text);
  write_text(dir / "unit.csv", read_text(kPx4));
  const auto r =
      run_magbench(dir, fmt::format("compare {} -o {}", shell_quoted(dir / "mine.json"), shell_quoted(dir / "out")));
  EXPECT_EQ(r.exit_code, 2) << experiment_text << "\n" << r.err;
  EXPECT_TRUE(r.out.empty());
  EXPECT_NE(r.err.find("mine.json"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(key), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "out"));
}

TEST(RecordingsExperiment, RefusesMalformedExperiments) {
  const std::string solvers = R"("solvers": [{"method": "als"}])";
  expect_refused(R"({"recordings": [{"file": "unit.csv", "scal": 2}], )" + solvers + "}", "\"scal\"");
  expect_refused(R"({"recordings": [{"file": "unit.csv", "scale": "big"}], )" + solvers + "}", "\"scale\"");
  expect_refused(R"({"recordings": [{"file": "unit.csv", "scale": -1}], )" + solvers + "}", "\"scale\"");
  expect_refused(R"({"recordings": [{"file": "missing.csv"}], )" + solvers + "}", "missing.csv");
  expect_refused(R"({"recordings": [{"file": "unit.csv", "columns": "mx,my"}], )" + solvers + "}", "\"columns\"");
  expect_refused(R"({"recordings": [{"file": "unit.csv", "units": "furlongs"}], )" + solvers + "}", "\"units\"");
  expect_refused(R"({"recordings": {"folder": "nowhere"}, )" + solvers + "}", "nowhere");
  expect_refused(R"({"recordings": [{"file": "unit.csv"}], "folds": 1, )" + solvers + "}", "\"folds\"");
  expect_refused(R"({"recordings": [{"file": "unit.csv"}], "trials": 3, )" + solvers + "}", "\"trials\"");
  expect_refused(R"({"recordings": [{"file": "unit.csv"}, {"file": "unit.csv"}], )" + solvers + "}", "'unit'");
  expect_refused(R"({"recordings": [{"file": "unit.csv"}], "solvers": [{"method": "ardupilot"}]})", "\"units\"");
  // The recording's own defects name the file, as calibrate does.
  expect_refused(R"({"recordings": [{"file": "unit.csv", "columns": "bx,by,bz"}], )" + solvers + "}", "unit.csv");
}

TEST(RecordingsExperiment, SameBytesWhateverTheThreadCountOrSharding) {
  ScratchDir dir;
  write_text(dir / "unit.csv", read_text(kPx4));
  // The first 3000 rows of the tumble with an accelerometer (the suite stays fast; the dip is scored).
  const std::string accmag = read_text(testing::kAccMag);
  std::size_t end = 0;
  for (int line = 0; line < 3001; ++line) end = accmag.find('\n', end) + 1;
  write_text(dir / "accmag.csv", accmag.substr(0, end));
  write_text(dir / "mine.json",
             json{{"recordings", {{{"file", "unit.csv"}, {"units", "G"}}, {{"file", "accmag.csv"}, {"units", "G"}}}},
                  {"solvers", "all"},
                  {"folds", 3}}
                 .dump());
  const std::string experiment = shell_quoted(dir / "mine.json");
  const std::vector<std::pair<std::string, std::string>> runs = {
      {"--threads 1", "one"}, {"--threads 2", "two"}, {"--shard 1/2", "s1"}, {"--shard 2/2 --threads 2", "s2"}};
  for (const auto& [flags, out] : runs) {
    const auto r = run_magbench(dir, fmt::format("compare {} {} -o {}", experiment, flags, shell_quoted(dir / out)));
    ASSERT_EQ(r.exit_code, 0) << flags << ": " << r.err;
  }
  const auto merged = run_magbench(dir, fmt::format("merge {} {} -o {}", shell_quoted(dir / "s1"),
                                                    shell_quoted(dir / "s2"), shell_quoted(dir / "merged")));
  ASSERT_EQ(merged.exit_code, 0) << merged.err;
  for (const char* file : {"results.csv", "results.json", "SUMMARY.md"}) {
    const std::string one = read_text(dir / "one" / file);
    EXPECT_FALSE(one.empty()) << file;
    EXPECT_EQ(one, read_text(dir / "two" / file)) << file;
    EXPECT_EQ(one, read_text(dir / "merged" / file)) << file;
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "one" / "time.csv"));
  // The accelerometer's columns are found in the header: the dip is scored on that recording only (where the
  // solver converged: ArduPilot's emulation refuses these 3000 rows on every fold).
  const json results = json::parse(read_text(dir / "one" / "results.json"));
  int dips = 0;
  for (const json& row : results["rows"]) {
    const bool scored = row["recording"] == "accmag" && row["failures"] == 0;
    EXPECT_EQ(row["dip_spread_deg"].is_null(), !scored) << row.dump();
    dips += scored ? 1 : 0;
  }
  EXPECT_GE(dips, 8);
  // One shard alone is not the run.
  const auto partial =
      run_magbench(dir, fmt::format("merge {} -o {}", shell_quoted(dir / "s1"), shell_quoted(dir / "partial")));
  EXPECT_EQ(partial.exit_code, 2);
  EXPECT_NE(partial.err.find("no shard"), std::string::npos) << partial.err;
}

}  // namespace
}  // namespace magbench
