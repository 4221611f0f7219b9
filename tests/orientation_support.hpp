// Helpers shared by the firmware orientation tests (test_orientation.cpp, test_mount_emit.cpp).
#pragma once

#include <cmath>
#include <stdexcept>

#include "magbench/firmware/orientation.hpp"
#include "magbench/models/types.hpp"

namespace magbench::testing {

// The firmware's table entry with this number (a test names only entries that exist).
inline const StandardRotation& rotation_entry(Firmware firmware, int number) {
  for (const StandardRotation& r : standard_rotations(firmware)) {
    if (r.number == number) return r;
  }
  throw std::logic_error("no such entry");
}

// The angle between two vectors in degrees, accurate near 0 and 180 (atan2 of |a x b| and a . b).
inline double angle_between_deg(const Vector3& a, const Vector3& b) {
  return rad_to_deg(std::atan2(a.cross(b).norm(), a.dot(b)));
}

}  // namespace magbench::testing
