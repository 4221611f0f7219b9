// Issue 15 section 2: the World Magnetic Model compiled into the program reproduces the official test
// values of WMM2025 and WMM2015 (data/wmm/, rounded to 0.1 nT and 0.01 degree) within 0.2 nT and 0.01
// degree, and the 100 WMM2025 rows of the geomagnetism package's table; dates become decimal years as
// NOAA's software makes them; dates, sites and models outside what
// is shipped are refused.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "magbench/models/types.hpp"
#include "magbench/models/wmm.hpp"

namespace magbench {
namespace {

constexpr double kFieldToleranceNt = 0.2;
constexpr double kAngleToleranceDeg = 0.01;

struct TestValue {
  double date = 0.0, alt_km = 0.0, lat = 0.0, lon = 0.0;
  double x = 0.0, y = 0.0, z = 0.0, h = 0.0, f = 0.0, incl = 0.0, decl = 0.0;
  int line = 0;
};

// The table's rows (header date,alt,lat,lon,x,y,z,h,f,incl,decl,gv; gv may be empty and is not used).
std::vector<TestValue> read_test_values(const std::string& name) {
  const std::string path = std::string(MAGBENCH_SOURCE_DIR) + "/data/wmm/" + name;
  std::ifstream in(path);
  EXPECT_TRUE(in) << path;
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line.rfind("date,alt,lat,lon,x,y,z,h,f,incl,decl,gv", 0), 0u) << path;
  std::vector<TestValue> rows;
  int number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    std::vector<double> v;
    std::stringstream fields(line);
    std::string field;
    while (std::getline(fields, field, ',') && v.size() < 11) v.push_back(std::stod(field));
    EXPECT_EQ(v.size(), 11u) << path << ":" << number;
    if (v.size() != 11) continue;
    rows.push_back({v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], number});
  }
  return rows;
}

// Every element of the row within the tolerances; returns the largest field difference in nT.
double expect_reproduced(const TestValue& t, const WmmModel& model, const std::string& table) {
  const GeomagneticField f = world_magnetic_field({t.lat, t.lon, 1000.0 * t.alt_km}, t.date, model);
  const std::string where =
      fmt::format("{}:{} ({} at {}, lat {}, lon {}, {} km)", table, t.line, model.name, t.date, t.lat, t.lon, t.alt_km);
  EXPECT_NEAR(f.north_nT, t.x, kFieldToleranceNt) << where;
  EXPECT_NEAR(f.east_nT, t.y, kFieldToleranceNt) << where;
  EXPECT_NEAR(f.down_nT, t.z, kFieldToleranceNt) << where;
  EXPECT_NEAR(f.horizontal_nT, t.h, kFieldToleranceNt) << where;
  EXPECT_NEAR(f.total_nT, t.f, kFieldToleranceNt) << where;
  EXPECT_NEAR(f.inclination_deg, t.incl, kAngleToleranceDeg) << where;
  EXPECT_NEAR(f.declination_deg, t.decl, kAngleToleranceDeg) << where;
  return std::max({std::abs(f.north_nT - t.x), std::abs(f.east_nT - t.y), std::abs(f.down_nT - t.z),
                   std::abs(f.horizontal_nT - t.h), std::abs(f.total_nT - t.f)});
}

TEST(Wmm, ShippedModelsAreCompiledInWithTheirValidity) {
  const auto& models = shipped_wmm_models();
  ASSERT_EQ(models.size(), 2u);
  EXPECT_EQ(models[0].name, "WMM2015");
  EXPECT_EQ(models[0].epoch, 2015.0);
  EXPECT_EQ(models[1].name, "WMM2025");
  EXPECT_EQ(models[1].epoch, 2025.0);
  for (const auto& m : models) {
    EXPECT_EQ(m.degree, 12) << m.name;
    EXPECT_EQ(m.valid_until(), m.epoch + 5.0) << m.name;
  }
  // g_1^0, the dipole, from the files' first lines.
  EXPECT_EQ(models[0].g[1], -29438.5);
  EXPECT_EQ(models[1].g[1], -29351.8);
  EXPECT_EQ(models[1].g_per_year[1], 12.0);
}

TEST(Wmm, ReproducesTheOfficialWmm2025TestValues) {
  const std::vector<TestValue> rows = read_test_values("WMM2025_test_values.csv");
  ASSERT_EQ(rows.size(), 12u);
  double worst = 0.0;
  for (const TestValue& t : rows)
    worst = std::max(worst, expect_reproduced(t, wmm_model_for(t.date), "WMM2025_test_values.csv"));
  RecordProperty("worst_nT", fmt::format("{:.3f}", worst));
}

// WMM2015's 12 official test values: 2015.0 and 2017.5, three sites, 0 and 100 km. The table's row at
// 2015.21096 (44.5364 N, 109.0461 W) is not one of them: no date reproduces its x, y and z together with
// these coefficients (x needs about 2015.5, y and z 2015.21; 1.8 nT apart at most), so it was computed from
// another coefficient set (data/wmm/README.md).
TEST(Wmm, ReproducesTheOfficialWmm2015TestValues) {
  const std::vector<TestValue> rows = read_test_values("WMM2015_test_values.csv");
  const WmmModel& model = shipped_wmm_model("WMM2015");
  int checked = 0;
  double worst = 0.0;
  for (const TestValue& t : rows) {
    if (t.date != 2015.0 && t.date != 2017.5) continue;
    EXPECT_EQ(&wmm_model_for(t.date), &model);
    worst = std::max(worst, expect_reproduced(t, model, "WMM2015_test_values.csv"));
    ++checked;
  }
  EXPECT_EQ(checked, 12);
  RecordProperty("worst_nT", fmt::format("{:.3f}", worst));
}

// The same table's 100 rows from 2025.0 to 2029.5 (ten sites and heights per half year) are WMM2025's.
TEST(Wmm, ReproducesTheTablesWmm2025Rows) {
  const std::vector<TestValue> rows = read_test_values("WMM2015_test_values.csv");
  int checked = 0;
  for (const TestValue& t : rows) {
    if (t.date < 2025.0) continue;
    const WmmModel& model = wmm_model_for(t.date);
    EXPECT_EQ(model.name, "WMM2025");
    expect_reproduced(t, model, "WMM2015_test_values.csv");
    ++checked;
  }
  EXPECT_EQ(checked, 100);
}

// NOAA's MAG_DateToYear: year + (day of year - 1) / days in the year; the table's 2015.21096 is 2015-03-19.
TEST(Wmm, DecimalYearIsTheStartOfTheDayOverTheDaysOfTheYear) {
  EXPECT_EQ(decimal_year({2025, 1, 1}), 2025.0);
  EXPECT_NEAR(decimal_year({2015, 3, 19}), 2015.21096, 0.5e-5);
  EXPECT_DOUBLE_EQ(decimal_year({2024, 12, 31}), 2024.0 + 365.0 / 366.0);  // leap year
  EXPECT_DOUBLE_EQ(decimal_year({2025, 12, 31}), 2025.0 + 364.0 / 365.0);
  EXPECT_DOUBLE_EQ(decimal_year({2000, 3, 1}), 2000.0 + 60.0 / 366.0);  // 2000 is a leap year, 1900 is not
  EXPECT_DOUBLE_EQ(decimal_year({1900, 3, 1}), 1900.0 + 59.0 / 365.0);
}

TEST(Wmm, DatesAreParsedStrictly) {
  const CalendarDate d = parse_iso_date("2027-07-02", "--date");
  EXPECT_EQ(iso_date(d), "2027-07-02");
  EXPECT_EQ(iso_date(parse_iso_date("2028-02-29", "--date")), "2028-02-29");
  for (const char* bad : {"2025-02-30", "2027-02-29", "2025-13-01", "2025-00-10", "2025-04-31", "2025-4-1", "20250401",
                          "2025-04-01T00", " 2025-04-01", "2025/04/01", "", "abcd-ef-gh"}) {
    EXPECT_THROW(parse_iso_date(bad, "--date"), InputError) << bad;
  }
}

TEST(Wmm, DatesOutsideEveryShippedModelAreRefusedWithTheRanges) {
  for (const double year : {2014.99, 2020.0, 2022.5, 2024.999, 2030.0, 2031.0}) {
    try {
      wmm_model_for(year);
      ADD_FAILURE() << year << " was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("WMM2015 for 2015.0 .. 2020.0, WMM2025 for 2025.0 .. 2030.0"),
                std::string::npos)
          << e.what();
    }
  }
  EXPECT_EQ(wmm_model_for(2029.999).name, "WMM2025");
  EXPECT_EQ(wmm_model_for(2015.0).name, "WMM2015");
  // A model asked for by name outside its validity is refused too (no silent extrapolation).
  EXPECT_THROW(world_magnetic_field({45.0, 10.0, 0.0}, 2024.0, shipped_wmm_model("WMM2015")), InputError);
  EXPECT_THROW(shipped_wmm_model("WMM2020"), InputError);
  EXPECT_THROW(world_magnetic_field({90.5, 0.0, 0.0}, 2026.0, wmm_model_for(2026.0)), InputError);
}

// At a geographic pole the recursions (which never divide by sin(colatitude)) give the limit of the
// field along the meridian: continuous with a site a hair away, and the total intensity independent of
// the longitude.
TEST(Wmm, PolesAreTheLimitOfTheFieldBesideThem) {
  const WmmModel& model = wmm_model_for(2026.0);
  for (const double lat : {90.0, -90.0}) {
    for (const double lon : {0.0, 75.0, -120.0}) {
      const GeomagneticField at = world_magnetic_field({lat, lon, 0.0}, 2026.0, model);
      const GeomagneticField beside = world_magnetic_field({lat - std::copysign(1e-7, lat), lon, 0.0}, 2026.0, model);
      EXPECT_TRUE(std::isfinite(at.east_nT) && std::isfinite(at.declination_deg));
      EXPECT_NEAR(at.north_nT, beside.north_nT, 0.01) << lat << " " << lon;
      EXPECT_NEAR(at.east_nT, beside.east_nT, 0.01) << lat << " " << lon;
      EXPECT_NEAR(at.down_nT, beside.down_nT, 0.01) << lat << " " << lon;
      EXPECT_NEAR(at.total_nT, world_magnetic_field({lat, 0.0, 0.0}, 2026.0, model).total_nT, 1e-6);
    }
  }
}

TEST(Wmm, CoefficientFilesAreCheckedWhenParsed) {
  const std::string header = "    2025.0            WMM-2025        2024-11-13\n";
  const std::string end = "999999999999999999999999999999999999999999999999\n";
  const WmmModel one = parse_wmm_coefficients(header +
                                                  "  1  0   -29351.8       0.0       12.0       0.0\n"
                                                  "  1  1    -1410.8    4545.4        9.7     -21.5\n" +
                                                  end,
                                              "t.COF");
  EXPECT_EQ(one.degree, 1);
  EXPECT_EQ(one.name, "WMM2025");
  EXPECT_EQ(one.h[2], 4545.4);
  const auto refused = [&](const std::string& text, const std::string& part) {
    try {
      parse_wmm_coefficients(text, "t.COF");
      ADD_FAILURE() << "accepted: " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    }
  };
  refused(header + "  1  0   -29351.8       0.0       12.0       0.0\n" + end, "no coefficients for n 1 m 1");
  refused(header + "  1  0   -29351.8       0.0       12.0\n" + end, "t.COF:2: expected 'n m g h dg dh'");
  refused(header + "  1  2   -29351.8       0.0       12.0       0.0\n" + end, "t.COF:2: degree 1 and order 2");
  refused(header + "  1e300  0   -29351.8       0.0       12.0       0.0\n" + end, "t.COF:2: degree 1e300 and order 0");
  refused(header + "  1.5  0   -29351.8       0.0       12.0       0.0\n" + end, "t.COF:2: degree 1.5");
  refused(header + "  1  0   -29351.8       0.0       12.0       0.0\n", "no closing line of nines");
  refused("2025.0 WMM-2025\n" + end, "t.COF:1: expected the header");
}

}  // namespace
}  // namespace magbench
