// magbench field, and --site for every command that takes --field: the World Magnetic Model's field at a
// place and date (models/wmm.hpp, docs/field.md).
#include <fmt/format.h>

#include <charconv>
#include <cmath>

#include "cli/commands.hpp"
#include "magbench/models/types.hpp"
#include "magbench/io/atomic_file.hpp"
#include "magbench/models/units.hpp"

namespace magbench::cli {
namespace {

// The height range the WMM technical reports state for the model: 1 km below to 850 km above the ellipsoid.
constexpr double kLowestHeightM = -1000.0, kHighestHeightM = 850000.0;
// The WMM report's zones near the magnetic poles, where the horizontal field is weak and the declination
// unreliable: below 2000 nT "blackout", below 6000 nT "caution" (the WMM technical reports, "blackout zones").
constexpr double kBlackoutHorizontalNt = 2000.0, kCautionHorizontalNt = 6000.0;

GeodeticSite parse_site(const std::string& text) {
  const std::string expected = fmt::format(
      "--site '{}': expected LAT,LON[,ALT_M]: geodetic latitude in [-90, 90] and longitude in [-180, 360) degrees, "
      "height in {:g} .. {:g} m above the WGS84 ellipsoid (default 0)",
      text, kLowestHeightM, kHighestHeightM);
  std::vector<double> values;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    double value = 0.0;
    const char* first = text.data() + start;
    const char* last = text.data() + comma;
    if (first != last && *first == '+') ++first;  // from_chars takes no '+'; "+-1" stays refused below
    const auto [end, error] = std::from_chars(first, last, value);
    if (first == last || error != std::errc() || end != last || !std::isfinite(value)) {
      throw InputError(fmt::format("{} ('{}' is not a number)", expected, text.substr(start, comma - start)));
    }
    values.push_back(value);
    if (comma == text.size()) break;
    start = comma + 1;
  }
  if (values.size() < 2 || values.size() > 3)
    throw InputError(fmt::format("{} ({} value{})", expected, values.size(), values.size() == 1 ? "" : "s"));
  const GeodeticSite site{values[0], values[1], values.size() == 3 ? values[2] : 0.0};
  if (std::abs(site.latitude_deg) > 90.0)
    throw InputError(fmt::format("{} (latitude {:g})", expected, site.latitude_deg));
  if (site.longitude_deg < -180.0 || site.longitude_deg >= 360.0) {
    throw InputError(fmt::format("{} (longitude {:g})", expected, site.longitude_deg));
  }
  if (site.height_m < kLowestHeightM || site.height_m > kHighestHeightM) {
    throw InputError(fmt::format("{} (height {:g} m)", expected, site.height_m));
  }
  return site;
}

const char* declination_zone(const GeomagneticField& f) {
  return f.horizontal_nT < kBlackoutHorizontalNt  ? "blackout"
         : f.horizontal_nT < kCautionHorizontalNt ? "caution"
                                                  : "normal";
}

std::string site_text(const GeodeticSite& s) {
  return fmt::format("{:g}, {:g}, {:g} m", s.latitude_deg, s.longitude_deg, s.height_m);
}

std::string field_text(const SiteField& s) {
  const GeomagneticField& f = s.field;
  std::string t =
      fmt::format("World Magnetic Model {} on {} (decimal year {:.4f})\n", s.model, iso_date(s.date), s.decimal_year);
  t += fmt::format("site: latitude {:g}, longitude {:g} degrees (geodetic), {:g} m above the WGS84 ellipsoid\n",
                   s.site.latitude_deg, s.site.longitude_deg, s.site.height_m);
  t += fmt::format("{:<18} {:>10.1f} nT\n", "north X", f.north_nT);
  t += fmt::format("{:<18} {:>10.1f} nT\n", "east Y", f.east_nT);
  t += fmt::format("{:<18} {:>10.1f} nT\n", "down Z", f.down_nT);
  t += fmt::format("{:<18} {:>10.1f} nT\n", "horizontal H", f.horizontal_nT);
  t += fmt::format("{:<18} {:>10.1f} nT\n", "total F", f.total_nT);
  t += fmt::format("{:<18} {:>10.2f} degrees (positive down)\n", "inclination I", f.inclination_deg);
  t += fmt::format("{:<18} {:>10.2f} degrees (positive east)\n", "declination D", f.declination_deg);
  const std::string zone = declination_zone(f);
  if (zone != "normal") {
    t += fmt::format(
        "note: the horizontal field is below {:g} nT (the model's {} zone near a magnetic pole): a compass's "
        "heading, and the declination, are {} here\n",
        zone == "blackout" ? kBlackoutHorizontalNt : kCautionHorizontalNt, zone,
        zone == "blackout" ? "unreliable" : "degraded");
  }
  return t;
}

}  // namespace

std::optional<SiteField> resolve_site(const SiteArgs& args) {
  if (args.site.empty()) {
    if (!args.date.empty()) throw InputError("--date is the date of --site's field: give --site LAT,LON[,ALT_M] too");
    if (!args.model.empty()) throw InputError("--model chooses --site's field model: give --site LAT,LON[,ALT_M] too");
    return std::nullopt;
  }
  SiteField out;
  out.site = parse_site(args.site);
  out.date = args.date.empty() ? today_utc() : parse_iso_date(args.date, "--date");
  out.decimal_year = decimal_year(out.date);
  const WmmModel* model = args.model.empty() ? nullptr : &shipped_wmm_model(args.model);
  for (const WmmModel& shipped : shipped_wmm_models()) {
    if (!model && shipped.covers(out.decimal_year)) model = &shipped;
  }
  if (!model || !model->covers(out.decimal_year)) {
    throw InputError(fmt::format(
        "--date {} (decimal year {:.4f}) is outside {}: the shipped models are {} (each range's end "
        "excluded)",
        iso_date(out.date), out.decimal_year,
        model ? model->name + "'s validity" : std::string("every shipped World Magnetic Model"), shipped_wmm_ranges()));
  }
  out.model = model->name;
  out.field = world_magnetic_field(out.site, out.decimal_year, *model);
  return out;
}

std::string ReferenceField::source() const {
  if (site)
    return fmt::format("{} at {} on {}, in {}", site->model, site_text(site->site), iso_date(site->date), units);
  return magnitude ? "--field" : "";
}

ReferenceField reference_field(const std::optional<double>& field, const SiteArgs& site, const std::string& units,
                               bool planar) {
  ReferenceField out;
  if (site.site.empty()) {
    resolve_site(site);  // refuses --date or --model without --site
    out.magnitude = field;
    return out;
  }
  if (field) throw InputError("--site gives the field from the World Magnetic Model: give --site or --field, not both");
  if (units.empty()) {
    throw InputError("--site gives the field in nT: give the units of the data with --units nT|uT|mG|G");
  }
  const double per_unit = nanotesla_per_unit(units);
  out.site = resolve_site(site);
  out.units = units;
  out.magnitude = (planar ? out.site->field.horizontal_nT : out.site->field.total_nT) / per_unit;
  return out;
}

nlohmann::json site_field_to_json(const SiteField& s) {
  const GeomagneticField& f = s.field;
  return {
      {"model", s.model},
      {"date", iso_date(s.date)},
      {"decimal_year", s.decimal_year},
      {"site",
       {{"latitude_deg", s.site.latitude_deg}, {"longitude_deg", s.site.longitude_deg}, {"height_m", s.site.height_m}}},
      {"north_nT", f.north_nT},
      {"east_nT", f.east_nT},
      {"down_nT", f.down_nT},
      {"horizontal_nT", f.horizontal_nT},
      {"total_nT", f.total_nT},
      {"inclination_deg", f.inclination_deg},
      {"declination_deg", f.declination_deg},
      {"declination_zone", declination_zone(f)}};
}

int run_field(const FieldArgs& args) {
  check_output_paths({args.output_path}, {});
  if (args.site.site.empty()) throw InputError("field: give the place with --site LAT,LON[,ALT_M]");
  const SiteField s = *resolve_site(args.site);
  emit(args.output_path, args.json ? site_field_to_json(s).dump(2) + "\n" : field_text(s));
  return 0;
}

}  // namespace magbench::cli
