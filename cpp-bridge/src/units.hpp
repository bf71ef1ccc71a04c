// Conversions between wheel surface speed and EPOS2 motor units.
#pragma once

#include <cstdint>

#include "config.hpp"

namespace tt {

/// Motor rpm for a wheel surface speed `v_mps` on wheel `i` (direction and
/// gear applied, rounded, clamped to the configured maximum). `clamped`
/// says whether the limit applied.
int32_t wheel_to_rpm(const Config& c, int i, double v_mps, bool* clamped);
/// Wheel surface speed, m/s, for a measured motor rpm on wheel `i`.
double rpm_to_wheel(const Config& c, int i, int32_t rpm);
/// Motor rpm of the configured maximum wheel speed.
double max_rpm(const Config& c);

}  // namespace tt
