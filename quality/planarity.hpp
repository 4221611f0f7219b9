// Whether a recording meant for a 2-D (--planar) calibration turned in a horizontal plane, as the 2-D
// model assumes: a 3-D tumble fitted in 2-D leaves a residual of a quarter of the field without an error.
#pragma once

#include <optional>

#include "magbench/models/types.hpp"
#include "magbench/quality/inspect.hpp"

namespace magbench {

// The z readings' standard deviation over the horizontal channels' RMS one above which the sensor did not
// stay level: a level turn keeps z constant, a tilt wobble of +-20 degrees gives about 0.3, a tumble 1.
inline constexpr double kMaxVerticalSpreadRatio = 0.5;

// A finding when the x, y, z readings are not those of a level turn; nothing when they are.
std::optional<Finding> not_planar_finding(const Samples<3>& xyz);

}  // namespace magbench
