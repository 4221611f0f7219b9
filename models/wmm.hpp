// The World Magnetic Model (WMM): the Earth's main field at a place and a date, from the spherical-harmonic
// coefficients NOAA NCEI and BGS publish every five years. WMM2025 and WMM2015 are compiled into the
// program (data/wmm/, docs/field.md). Conventions: geodetic latitude and height above the WGS84 ellipsoid,
// field components north, east, down in nanotesla, angles in degrees.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace magbench {

// One model: Gauss coefficients g, h (nT) at the epoch and their secular variation (nT/year), for degree
// n = 1 .. degree and order m = 0 .. n, stored at index n (n + 1) / 2 + m (index 0, n = 0, is unused).
struct WmmModel {
  std::string name;          // "WMM2025"
  std::string release_date;  // as the file states it, "2024-11-13"
  double epoch = 0.0;        // decimal year of the coefficients
  int degree = 0;
  std::vector<double> g, h, g_per_year, h_per_year;

  // The published validity: [epoch, epoch + 5), decimal years (the next model starts at epoch + 5).
  double valid_from() const { return epoch; }
  double valid_until() const { return epoch + 5.0; }
  bool covers(double decimal_year) const { return decimal_year >= valid_from() && decimal_year < valid_until(); }
};

// Parses the text of a NOAA .COF file (header line: epoch, name, release date; lines "n m g h dg dh";
// ends with a line of nines). Every (n, m) up to the highest degree must be given once. Throws InputError
// naming `source` and the line.
WmmModel parse_wmm_coefficients(std::string_view text, std::string_view source);

// The models compiled into the program, oldest first (parsed once).
const std::vector<WmmModel>& shipped_wmm_models();
// The shipped model by name ("WMM2025"); throws InputError naming the shipped ones.
const WmmModel& shipped_wmm_model(const std::string& name);
// The shipped model whose validity covers the date; throws InputError stating every model's range.
const WmmModel& wmm_model_for(double decimal_year);
// "WMM2015 for 2015.0 .. 2020.0, WMM2025 for 2025.0 .. 2030.0" (for messages).
std::string shipped_wmm_ranges();

struct GeodeticSite {
  double latitude_deg = 0.0;   // geodetic, -90 .. 90
  double longitude_deg = 0.0;  // east positive, any value (periodic)
  double height_m = 0.0;       // above the WGS84 ellipsoid
};

struct GeomagneticField {
  double north_nT = 0.0, east_nT = 0.0, down_nT = 0.0;  // X, Y, Z in the geodetic (local level) frame
  double horizontal_nT = 0.0;                           // H = sqrt(X^2 + Y^2)
  double total_nT = 0.0;                                // F = sqrt(H^2 + Z^2)
  double inclination_deg = 0.0;                         // dip, atan2(Z, H), positive down
  double declination_deg = 0.0;                         // atan2(Y, X), positive east of true north
};

// The model's field at the site and date. Throws InputError for a date outside the model's validity or a
// latitude outside -90 .. 90 or a non-finite value. At a geographic pole, where north and east are
// undefined, the result is the limit of the field along the site's meridian (longitude).
GeomagneticField world_magnetic_field(const GeodeticSite& site, double decimal_year, const WmmModel& model);

// A calendar date (proleptic Gregorian).
struct CalendarDate {
  int year = 0, month = 0, day = 0;
};
// "YYYY-MM-DD", four-digit year, a day that exists (2025-02-30 is refused); throws InputError naming `what`.
CalendarDate parse_iso_date(const std::string& text, std::string_view what);
std::string iso_date(const CalendarDate& date);
// Today in UTC.
CalendarDate today_utc();
// NOAA's convention (the WMM software's MAG_DateToYear): year + (day of year - 1) / days in the year, the
// start of the day: 2015-03-19 is 2015 + 77 / 365 = 2015.21096.
double decimal_year(const CalendarDate& date);

}  // namespace magbench
