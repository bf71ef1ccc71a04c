#include "startup.hpp"

#include <cmath>
#include <cstdio>

#include "canopen.hpp"
#include "units.hpp"

namespace tt {
namespace {

constexpr uint32_t kInvalid = 0x80000000u;  // COB-ID bit 31: PDO not valid
constexpr uint32_t kNoRtr = 0x40000000u;    // COB-ID bit 30: no remote frames

struct Pdo {
  uint16_t comm, map;
  uint32_t cob;
  std::vector<uint32_t> entries;
  bool rx;
};

}  // namespace

std::vector<SdoWrite> configuration_writes(const Config& c, uint8_t node) {
  std::vector<SdoWrite> w;
  const uint32_t id = node;
  // The EPOS2's RPDOs 2-4 are valid at power-on (controlword with the mode,
  // target position, target velocity) and TPDOs 3-4 may have been enabled
  // by an earlier user: invalidate every PDO the bridge does not use, so
  // no stray frame can command the drive.
  for (uint16_t k = 1; k < 4; ++k)
    w.push_back({static_cast<uint16_t>(0x1400 + k), 1, kInvalid | (0x200u + 0x100u * k + id), 4});
  for (uint16_t k = 2; k < 4; ++k)
    w.push_back(
        {static_cast<uint16_t>(0x1800 + k), 1, kInvalid | kNoRtr | (0x180u + 0x100u * k + id), 4});
  // SYNC: RPDOs apply and TPDOs answer at each SYNC (type 1). Without it,
  // RPDOs apply at once and TPDOs go out when their data change (type
  // 255), no sooner than the inhibit time (0x1800:3, in 100 us). The EPOS2
  // has no TPDO event timer.
  const uint32_t type = c.sync ? 1 : 255;
  const auto inhibit = static_cast<uint32_t>(c.sync ? 0 : std::lround(c.tpdo_inhibit_ms * 10.0));
  const Pdo pdos[] = {
      {0x1400, 0x1600, canopen::cob::kRpdo1 + id, {0x60400010, 0x60FF0020}, true},
      {0x1800, 0x1A00, canopen::cob::kTpdo1 + id, {0x60410010, 0x606C0020, 0x60780010}, false},
      {0x1801, 0x1A01, canopen::cob::kTpdo2 + id, {0x60640020}, false},
  };
  for (const Pdo& p : pdos) {
    const uint32_t flags = p.rx ? 0 : kNoRtr;
    w.push_back({p.comm, 1, kInvalid | flags | p.cob, 4});
    w.push_back({p.map, 0, 0, 1});
    for (size_t k = 0; k < p.entries.size(); ++k)
      w.push_back({p.map, static_cast<uint8_t>(k + 1), p.entries[k], 4});
    w.push_back({p.map, 0, static_cast<uint32_t>(p.entries.size()), 1});
    w.push_back({p.comm, 2, type, 1});
    if (!p.rx) w.push_back({p.comm, 3, inhibit, 2});
    w.push_back({p.comm, 1, flags | p.cob, 4});
  }
  // Profile Velocity Mode and its limits.
  w.push_back({0x6060, 0, 3, 1});
  w.push_back({0x607F, 0, static_cast<uint32_t>(std::ceil(max_rpm(c))), 4});
  w.push_back({0x6083, 0, c.profile_acceleration_rpm_s, 4});
  w.push_back({0x6084, 0, c.profile_deceleration_rpm_s, 4});
  w.push_back({0x6085, 0, c.quickstop_deceleration_rpm_s, 4});
  w.push_back({0x60FF, 0, 0, 4});
  // Heartbeats: the drive's own, and its watch on the bridge's.
  w.push_back({0x1017, 0, static_cast<uint32_t>(c.drive_heartbeat_ms), 2});
  w.push_back({0x1016, 1,
               static_cast<uint32_t>(c.master_node_id) << 16 |
                   static_cast<uint32_t>(c.consumer_heartbeat_ms),
               4});
  return w;
}

SdoWrite controlword_write(uint16_t controlword) {
  return {0x6040, 0, controlword, 2};
}

SdoWrite clear_errors_write() {
  return {0x1003, 0, 0, 1};
}

SdoWrite disarm_heartbeat_write() {
  return {0x1016, 1, 0, 4};
}

std::vector<SdoWrite> other_writes() {
  return {controlword_write(canopen::controlword::kShutdown), clear_errors_write(),
          disarm_heartbeat_write()};
}

bool is_mapping(const SdoWrite& w) {
  return (w.index >= 0x1600 && w.index < 0x1800) || (w.index >= 0x1A00 && w.index < 0x1C00);
}

std::optional<std::string> limits_problem(const Config& c, const DriveLimits& d) {
  char b[400];
  if (d.velocity_notation != 0 || d.velocity_dimension != 0xA4) {
    std::snprintf(b, sizeof b,
                  "velocity units are notation index 0x608B = %d and dimension index 0x608C = "
                  "0x%02X; the bridge converts to rpm (0x608B = 0, 0x608C = 0xA4): write those "
                  "and store them (0x1010:1 = 0x65766173)",
                  d.velocity_notation, d.velocity_dimension);
    return std::string(b);
  }
  const struct {
    const char* key;
    uint32_t value;
    const char* object;
  } accel[] = {
      {"drive.profile_acceleration_rpm_s", c.profile_acceleration_rpm_s, "0x6083"},
      {"drive.profile_deceleration_rpm_s", c.profile_deceleration_rpm_s, "0x6084"},
      {"drive.quickstop_deceleration_rpm_s", c.quickstop_deceleration_rpm_s, "0x6085"},
  };
  for (const auto& a : accel) {
    if (a.value > d.max_acceleration) {
      std::snprintf(b, sizeof b,
                    "%s = %u rpm/s (%s) is above the drive's max acceleration 0x60C5 = %u "
                    "rpm/s: lower the key, or raise 0x60C5 if the mechanics allow it",
                    a.key, a.value, a.object, d.max_acceleration);
      return std::string(b);
    }
  }
  const double rpm = std::ceil(max_rpm(c));
  if (rpm > static_cast<double>(d.max_motor_speed)) {
    std::snprintf(b, sizeof b,
                  "drive.max_velocity_mps = %.3f m/s is %.0f motor rpm (0x607F), above the "
                  "drive's maximal motor speed 0x6410:04 = %u rpm: lower drive.max_velocity_mps "
                  "or check drive.gear_ratio and the motor data",
                  c.max_velocity_mps, rpm, d.max_motor_speed);
    return std::string(b);
  }
  return std::nullopt;
}

bool communication_fault(uint16_t code) {
  switch (code) {
    case 0x8110:
    case 0x8111:
    case 0x8120:
    case 0x8130:
    case 0x81FD:
    case 0x81FE:
    case 0x81FF:
      return true;
    default:
      return false;
  }
}

FaultAction classify_fault(bool in_fault, uint8_t error_register,
                           const std::vector<uint32_t>& history) {
  if (!in_fault) return FaultAction::kNone;
  // Error register: bit 0 generic, bit 4 communication; any other bit is a
  // current, voltage, temperature, profile or manufacturer error.
  if ((error_register & ~0x11u) != 0 || history.empty()) return FaultAction::kNeedsReset;
  for (uint32_t e : history)
    if (!communication_fault(static_cast<uint16_t>(e & 0xFFFF))) return FaultAction::kNeedsReset;
  return FaultAction::kAutoReset;
}

std::string describe_errors(const std::vector<uint32_t>& history) {
  std::string s;
  for (uint32_t e : history) {
    char b[96];
    const auto code = static_cast<uint16_t>(e & 0xFFFF);
    std::snprintf(b, sizeof b, "%s0x%04X (%s)", s.empty() ? "" : ", ", code,
                  canopen::emcy_text(code));
    s += b;
  }
  return s.empty() ? "none recorded" : s;
}

}  // namespace tt
