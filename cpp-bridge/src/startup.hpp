// What the bridge writes to each EPOS2 at start-up, and the decisions it
// makes from what it reads: pure functions of the configuration and the
// values read, so that a unit test can hold every write against the
// drive's published object dictionary (EDS) and every decision against
// hand-picked cases.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "config.hpp"

namespace tt {

/// One expedited SDO download.
struct SdoWrite {
  uint16_t index;
  uint8_t sub;
  uint32_t value;
  /// Bytes (1, 2 or 4): the object's size in the dictionary.
  uint8_t len;
};

/// The configuration writes of one node, in order: unused PDOs invalidated;
/// RPDO1 (controlword + target velocity), TPDO1 (statusword + velocity
/// actual + current actual) and TPDO2 (position actual) disabled, mapped
/// and enabled again; profile velocity mode and its limits; the drive's
/// heartbeat and its consumer on the bridge's heartbeat.
std::vector<SdoWrite> configuration_writes(const Config& c, uint8_t node);

/// The controlword (0x6040), for each step of the CiA 402 state machine.
SdoWrite controlword_write(uint16_t controlword);
/// Clearing the error history (0x1003:0 = 0), after each successful start.
SdoWrite clear_errors_write();
/// Disarming the heartbeat consumer (0x1016:1 = 0), on a clean exit.
SdoWrite disarm_heartbeat_write();
/// Every write the bridge makes outside configuration_writes (the three
/// above), for the test against the dictionary.
std::vector<SdoWrite> other_writes();

/// Whether a write configures a PDO mapping, so that the bridge reads it
/// back.
bool is_mapping(const SdoWrite& w);

/// What the drive says fixes its units and limits (read at start-up).
struct DriveLimits {
  int8_t velocity_notation = 0;            // 0x608B
  uint8_t velocity_dimension = 0xA4;       // 0x608C (0xA4: rpm)
  uint32_t max_acceleration = 0xFFFFFFFF;  // 0x60C5, rpm/s
  uint32_t max_motor_speed = 25000;        // 0x6410:04, rpm
};

/// Why the configuration cannot run on a drive with these units and
/// limits (naming the key and both values), or nullopt if it can.
std::optional<std::string> limits_problem(const Config& c, const DriveLimits& d);

/// EPOS2 error codes that the bridge's own absence or the bus cause: the
/// bridge's heartbeat missing (0x8130), CAN overruns and queue overflows
/// (0x8110, 0x8111, 0x81FE, 0x81FF), error-passive (0x8120) and bus-off
/// (0x81FD). A COB-ID collision (0x8150) or a PDO length error (0x8210) is
/// a configuration fault and is not among them.
bool communication_fault(uint16_t code);

/// What to do about a drive found at start-up.
enum class FaultAction {
  kNone,       // not in Fault
  kAutoReset,  // in Fault with communication errors only: reset and log
  kNeedsReset  // any other fault: needs --reset-faults or fault_reset_t
};
/// `history` is the error history (0x1003:1..n, newest first), which the
/// bridge clears after each successful start, so it holds the errors since.
FaultAction classify_fault(bool in_fault, uint8_t error_register,
                           const std::vector<uint32_t>& history);

/// "0x8130 (CAN heartbeat error (life guard)), 0x2310 (over current)".
std::string describe_errors(const std::vector<uint32_t>& history);

}  // namespace tt
