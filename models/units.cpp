#include "magbench/models/units.hpp"

#include <fmt/format.h>

#include "magbench/models/types.hpp"  // InputError

namespace magbench {

double nanotesla_per_unit(const std::string& units) {
  if (units == "nT") return 1.0;
  if (units == "uT") return 1000.0;
  if (units == "mG") return 100.0;
  if (units == "G") return 100000.0;
  throw InputError(fmt::format("--units '{}': expected nT, uT, mG or G", units));
}

double convert_units(double value, const std::string& from, const std::string& to) {
  const double f = nanotesla_per_unit(from), t = nanotesla_per_unit(to);
  return f >= t ? value * (f / t) : value / (t / f);  // f / t or t / f: an exact integer
}

template <int Dim>
Calibration<Dim> convert_units(const Calibration<Dim>& calibration, const std::string& from, const std::string& to) {
  Calibration<Dim> out = calibration;
  for (int i = 0; i < Dim; ++i) out.offset(i) = convert_units(calibration.offset(i), from, to);
  out.field_norm = convert_units(calibration.field_norm, from, to);
  return out;
}
template Calibration<2> convert_units<2>(const Calibration<2>&, const std::string&, const std::string&);
template Calibration<3> convert_units<3>(const Calibration<3>&, const std::string&, const std::string&);

}  // namespace magbench
