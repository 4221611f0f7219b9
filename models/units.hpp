// Magnetic field units, one table for the whole project. W is dimensionless (raw and corrected are in the
// same units), so only a calibration's offset and field carry units.
#pragma once

#include <string>

#include "magbench/models/calibration.hpp"

namespace magbench {

// Magnetic field units: nanotesla per unit, exact ("nT" 1, "uT" 1000, "mG" 100, "G" 100000). Throws
// InputError naming --units.
double nanotesla_per_unit(const std::string& units);
// The calibration's offset and field from `from` units to `to` units, with one rounding each (the ratio of
// two units is an integer or the inverse of one).
template <int Dim>
Calibration<Dim> convert_units(const Calibration<Dim>& calibration, const std::string& from, const std::string& to);
double convert_units(double value, const std::string& from, const std::string& to);
// Readings from `from` units to `to` units: multiplied by the ratio (one rounding of the ratio, one per value).
template <int Dim>
Samples<Dim> samples_in_units(const Samples<Dim>& samples, const std::string& from, const std::string& to) {
  return from == to ? samples : Samples<Dim>(samples * convert_units(1.0, from, to));
}

}  // namespace magbench
