// Issue 15 section 2 on the command line: `magbench field` prints the World Magnetic Model's field (the
// official test values, read from data/wmm/, not from the program), refuses bad sites, dates and dates
// outside every shipped model; --site with --units stands in for --field in calibrate, inspect and
// recommend, and inspect warns when the recording's radius is far from the model's field in those units.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "magbench/models/wmm.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::contains;
using testing::expect_refused;
using testing::run_magbench;
using testing::RunResult;
using testing::ScratchDir;
using testing::shell_quoted;
using testing::write_text;

// Row `line` (1 = the header) of a test table, as numbers: date,alt,lat,lon,x,y,z,h,f,incl,decl.
std::vector<double> test_row(const std::string& table, int line) {
  std::ifstream in(std::string(MAGBENCH_SOURCE_DIR) + "/data/wmm/" + table);
  std::string text;
  for (int i = 0; i < line; ++i) std::getline(in, text);
  std::vector<double> v;
  std::stringstream fields(text);
  std::string field;
  while (std::getline(fields, field, ',') && v.size() < 11) v.push_back(std::stod(field));
  EXPECT_EQ(v.size(), 11u) << table << ":" << line;
  return v;
}

void expect_field_json(const json& j, const std::vector<double>& row, const std::string& model,
                       const std::string& date) {
  for (const char* key : {"model", "date", "north_nT", "east_nT", "down_nT", "horizontal_nT", "total_nT",
                          "inclination_deg", "declination_deg", "site"}) {
    EXPECT_TRUE(j.contains(key)) << key << " in " << j.dump();
  }
  EXPECT_EQ(j.value("model", ""), model);
  EXPECT_EQ(j.value("date", ""), date);
  EXPECT_NEAR(j.value("north_nT", 0.0), row[4], 0.2);
  EXPECT_NEAR(j.value("east_nT", 0.0), row[5], 0.2);
  EXPECT_NEAR(j.value("down_nT", 0.0), row[6], 0.2);
  EXPECT_NEAR(j.value("horizontal_nT", 0.0), row[7], 0.2);
  EXPECT_NEAR(j.value("total_nT", 0.0), row[8], 0.2);
  EXPECT_NEAR(j.value("inclination_deg", 0.0), row[9], 0.01);
  EXPECT_NEAR(j.value("declination_deg", 0.0), row[10], 0.01);
}

TEST(CliField, JsonIsTheOfficialTestValue) {
  ScratchDir dir;
  // WMM2025_test_values.csv line 4: 2025.0, 0 km, 80 S, 240 E (a longitude beyond 180).
  const std::vector<double> row = test_row("WMM2025_test_values.csv", 4);
  ASSERT_EQ(row[0], 2025.0);
  RunResult r = run_magbench(dir, fmt::format("field --site={:g},{:g} --date 2025-01-01 --json", row[2], row[3]));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_field_json(json::parse(r.out), row, "WMM2025", "2025-01-01");
  // WMM2015_test_values.csv line 5: 2015.0, 100 km above the ellipsoid, 80 N, 0 E; the model by date.
  const std::vector<double> row15 = test_row("WMM2015_test_values.csv", 5);
  ASSERT_EQ(row15[0], 2015.0);
  r = run_magbench(
      dir, fmt::format("field --site {:g},{:g},{:g} --date 2015-01-01 --json", row15[2], row15[3], 1000 * row15[1]));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  expect_field_json(j, row15, "WMM2015", "2015-01-01");
  EXPECT_EQ(j["site"].value("height_m", 0.0), 100000.0);
}

TEST(CliField, TextIsATableOfTheSameField) {
  ScratchDir dir;
  const RunResult r = run_magbench(dir, "field --site 80,0 --date 2025-01-01");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(contains(r.out, "WMM2025 on 2025-01-01")) << r.out;
  EXPECT_TRUE(contains(r.out, "55178.5 nT")) << r.out;  // total F, WMM2025_test_values.csv line 2
  EXPECT_TRUE(contains(r.out, "83.21 degrees")) << r.out;
}

TEST(CliField, BadSitesAreRefused) {
  ScratchDir dir;
  for (const char* site : {"91,0", "-90.5,0", "10", "1,2,3,4", "a,2", "10,360", "10,-181", "1,,2", "1,2,", "nan,2",
                           "10,20,1e7", "10,20,-5000", "10;20"}) {
    expect_refused(run_magbench(dir, fmt::format("field --site='{}' --date 2026-01-01", site)), "--site", site);
  }
  expect_refused(run_magbench(dir, "field --date 2026-01-01"), "--site", "no --site");
}

TEST(CliField, BadDatesAndDatesOutsideEveryModelAreRefusedWithTheRanges) {
  ScratchDir dir;
  for (const char* date : {"2025-02-30", "2026-13-01", "2026-1-1", "01/02/2026", "tomorrow", "2026-01-01T12"}) {
    expect_refused(run_magbench(dir, fmt::format("field --site 10,20 --date '{}'", date)), "--date", date);
  }
  const std::string ranges = "WMM2015 for 2015.0 .. 2020.0, WMM2025 for 2025.0 .. 2030.0";
  for (const char* date : {"2014-12-31", "2020-01-01", "2022-06-15", "2030-01-01"}) {
    expect_refused(run_magbench(dir, fmt::format("field --site 10,20 --date {}", date)), ranges, date);
  }
  expect_refused(run_magbench(dir, "field --site 10,20 --date 2026-01-01 --model WMM2015"), ranges, "WMM2015 in 2026");
  expect_refused(run_magbench(dir, "field --site 10,20 --date 2026-01-01 --model WMM2020"), "WMM2015, WMM2025",
                 "no such model");
}

// Without --date the field is today's (UTC): the model covering today, or the refusal with the ranges.
TEST(CliField, TheDefaultDateIsTodayUtc) {
  ScratchDir dir;
  const CalendarDate today = today_utc();
  const RunResult r = run_magbench(dir, "field --site 10,20 --json");
  bool covered = false;
  for (const auto& m : shipped_wmm_models()) covered = covered || m.covers(decimal_year(today));
  if (covered) {
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(json::parse(r.out).value("date", ""), iso_date(today));
  } else {
    expect_refused(r, "WMM2015 for 2015.0", "today outside every model");
  }
}

// A 3-D recording in microtesla of a 53 uT field (the model's 53.03 uT at 45.5 N, 73.6 W on 2026-06-01).
std::string recording_in_microtesla(const ScratchDir& dir) {
  write_text(
      dir / "scenario.json",
      R"({"field": {"magnitude": 53.0}, "sensor": {"scale_factors": [1.06, 0.95, 1.01], "hard_iron": [12, -8, 20]},
                 "noise": {"sigma": 0.05}, "sampling": {"samples": 400}})");
  EXPECT_EQ(
      run_magbench(dir, "simulate " + shell_quoted(dir / "scenario.json") + " -o " + shell_quoted(dir / "raw.csv"))
          .exit_code,
      0);
  return shell_quoted(dir / "raw.csv");
}

const char* const kSite = "--site 45.5,-73.6 --date 2026-06-01";

TEST(CliSite, SiteNeedsUnitsAndExcludesField) {
  ScratchDir dir;
  const std::string raw = recording_in_microtesla(dir);
  for (const char* command : {"calibrate", "inspect", "recommend --trials 1"}) {
    expect_refused(run_magbench(dir, fmt::format("{} {} {}", command, kSite, raw)), "--units", command);
    expect_refused(run_magbench(dir, fmt::format("{} {} --units uT --field 53 {}", command, kSite, raw)), "not both",
                   command);
    expect_refused(run_magbench(dir, fmt::format("{} --date 2026-06-01 --units uT {}", command, raw)), "--site",
                   command);
    expect_refused(run_magbench(dir, fmt::format("{} --site 45.5,-73.6 --date 2022-06-01 --units uT {}", command, raw)),
                   "WMM2025 for 2025.0 .. 2030.0", command);
    expect_refused(run_magbench(dir, fmt::format("{} --site 95,0 --units uT {}", command, raw)), "--site '95,0'",
                   command);
    expect_refused(run_magbench(dir, fmt::format("{} {} --units furlongs {}", command, kSite, raw)), "--units",
                   command);
  }
}

// calibrate --site S --units uT gives the calibration of --field with the model's total in microtesla.
TEST(CliSite, CalibrateWithASiteIsCalibrateWithTheModelsField) {
  ScratchDir dir;
  const std::string raw = recording_in_microtesla(dir);
  const RunResult field = run_magbench(dir, fmt::format("field {} --json", kSite));
  ASSERT_EQ(field.exit_code, 0) << field.err;
  const json model = json::parse(field.out);
  const double total_uT = model["total_nT"].get<double>() / 1000.0;
  const RunResult by_site = run_magbench(dir, fmt::format("calibrate -q {} --units uT {}", kSite, raw));
  const RunResult by_field =
      run_magbench(dir, fmt::format("calibrate -q --field {:.17g} --units uT {}", total_uT, raw));
  ASSERT_EQ(by_site.exit_code, 0) << by_site.err;
  ASSERT_EQ(by_field.exit_code, 0) << by_field.err;
  const json a = json::parse(by_site.out), b = json::parse(by_field.out);
  EXPECT_EQ(a["matrix"], b["matrix"]);
  EXPECT_EQ(a["offset"], b["offset"]);
  EXPECT_EQ(a["field"].get<double>(), total_uT);
  EXPECT_FALSE(b.contains("site_field"));
  // The model's field there, the inclination for an alignment's start.
  ASSERT_TRUE(a.contains("site_field")) << by_site.out;
  const json& s = a["site_field"];
  EXPECT_EQ(s.value("model", ""), "WMM2025");
  EXPECT_EQ(s.value("date", ""), "2026-06-01");
  EXPECT_EQ(s.value("units", ""), "uT");
  EXPECT_EQ(s.value("field_in_units", 0.0), total_uT);
  EXPECT_EQ(s.value("inclination_deg", 0.0), model.value("inclination_deg", 1.0));
  // --planar: a level turn sees the horizontal intensity.
  const RunResult planar = run_magbench(dir, fmt::format("calibrate -q --planar {} --units uT {}", kSite, raw));
  ASSERT_EQ(planar.exit_code, 0) << planar.err;
  EXPECT_EQ(json::parse(planar.out)["field"].get<double>(), model["horizontal_nT"].get<double>() / 1000.0);
}

const char* const kMismatch = "a units mistake, or iron nearby";

TEST(CliSite, InspectWarnsWhenTheUnitsAreWrongBy1000) {
  ScratchDir dir;
  const std::string raw = recording_in_microtesla(dir);
  // Right units: the radius (gains 0.95 .. 1.06) is within 15 % of the model's field; no warning.
  RunResult r = run_magbench(dir, fmt::format("inspect {} --units uT --json {}", kSite, raw));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json j = json::parse(r.out);
  EXPECT_FALSE(contains(j["findings"].dump(), kMismatch)) << r.out;
  EXPECT_NEAR(j["reference_field"].value("radius_over_field", 0.0), 1.0, 0.05) << r.out;
  EXPECT_EQ(j["reference_field"]["site_field"].value("model", ""), "WMM2025");
  // nT: the model's field is 1000 times the recording's radius, in the JSON's findings and in the text.
  r = run_magbench(dir, fmt::format("inspect {} --units nT --json {}", kSite, raw));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = json::parse(r.out);
  EXPECT_TRUE(contains(j["findings"].dump(), kMismatch)) << r.out;
  EXPECT_NEAR(j["reference_field"].value("radius_over_field", 0.0), 0.001, 0.0001) << r.out;
  r = run_magbench(dir, fmt::format("inspect {} --units nT {}", kSite, raw));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(contains(r.out, kMismatch)) << r.out;
  EXPECT_TRUE(contains(r.out, "WMM2025 at 45.5, -73.6, 0 m on 2026-06-01, in nT")) << r.out;
  // The same check against --field, without --units.
  r = run_magbench(dir, "inspect --field 53000 " + raw);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(contains(r.out, kMismatch)) << r.out;
  r = run_magbench(dir, "inspect --field 53 " + raw);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_FALSE(contains(r.out, kMismatch)) << r.out;
}

// recommend takes --site too, and its next command repeats it with the date resolved.
TEST(CliSite, RecommendsACalibrateCommandWithTheSite) {
  ScratchDir dir;
  const std::string raw = recording_in_microtesla(dir);
  const RunResult r = run_magbench(dir, fmt::format("recommend --trials 2 {} --units uT {}", kSite, raw));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(contains(r.out, "--site=45.5,-73.6 --date 2026-06-01 --units uT")) << r.out;
}

}  // namespace
}  // namespace magbench
