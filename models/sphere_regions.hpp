// MotionCal's partition of the sphere into 100 regions of equal area (quality.c, sphere_region): 1 polar cap
// at each pole above latitude 78.52 deg, 15 regions in each zone down to 42.84 deg, 34 in each zone down to the
// equator. Geometry of directions only: the firmware gates (firmware/gates.hpp) and the recording's coverage
// (quality/inspect.hpp) both count samples by it.
#pragma once

#include "magbench/models/types.hpp"

namespace magbench {

int sphere_region(const Vector3& direction);  // 0 .. 99; any non-zero vector, its length ignored
Vector3 sphere_region_centre(int region);     // unit vector at the region's middle latitude and longitude

}  // namespace magbench
