#include "units.hpp"

#include <cmath>

namespace tt {
namespace {
constexpr double kPi = 3.14159265358979323846;
double rpm_per_mps(const Config& c) {
  return c.gear_ratio * 60.0 / (2.0 * kPi * c.wheel_radius_m);
}
}  // namespace

double max_rpm(const Config& c) {
  return c.max_velocity_mps * rpm_per_mps(c);
}

int32_t wheel_to_rpm(const Config& c, int i, double v_mps, bool* clamped) {
  double v = v_mps;
  bool cl = false;
  if (v > c.max_velocity_mps) {
    v = c.max_velocity_mps;
    cl = true;
  } else if (v < -c.max_velocity_mps) {
    v = -c.max_velocity_mps;
    cl = true;
  }
  if (clamped) *clamped = cl;
  return static_cast<int32_t>(std::lround(v * rpm_per_mps(c) * c.direction[i]));
}

double rpm_to_wheel(const Config& c, int i, int32_t rpm) {
  return static_cast<double>(rpm) * c.direction[i] / rpm_per_mps(c);
}

}  // namespace tt
