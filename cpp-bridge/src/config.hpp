// The bridge's configuration: a TOML file (the subset of sections, numbers,
// booleans, strings and arrays of numbers that it needs), validated as a
// whole so that an error names the key and the file line.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>

namespace tt {

constexpr int kWheels = 4;

/// A configuration error; what() names the file, line or key.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Config {
  // [bus]
  /// The bridge's own node ID: it produces its heartbeat on 0x700 + this.
  uint8_t master_node_id = 127;
  /// Bit rate, bit/s (used for the bus-load report).
  int bitrate = 1000000;
  /// The bridge's heartbeat period, ms.
  int heartbeat_ms = 40;
  /// The drives' heartbeat consumer time (0x1016) for the bridge, ms: a
  /// drive stops this long after the bridge's last heartbeat. Above the
  /// period; (consumer - 1) / period - 1 heartbeats in a row may be missed
  /// (two at 40 ms against 150 ms).
  int consumer_heartbeat_ms = 150;
  /// The drives' heartbeat producer period (0x1017), ms.
  int drive_heartbeat_ms = 50;
  /// Send SYNC after each command; TPDOs then answer each SYNC.
  bool sync = true;
  /// Feedback and housekeeping period, ms.
  int cycle_ms = 20;
  /// Without SYNC, the TPDOs go out when their data change, no sooner than
  /// this after the last one (0x1800:3, in 0.1 ms steps), ms.
  double tpdo_inhibit_ms = 10.0;
  /// ROVER_DRIVE_STATUS rate, Hz (and on every change).
  double status_hz = 10.0;

  // [timeouts]
  /// No wheel command for this long: quick stop, s.
  double command_s = 0.25;
  /// A drive's heartbeat older than this: lost, ms.
  int drive_lost_ms = 200;
  int sdo_ms = 100;
  int sdo_retries = 3;
  int bootup_ms = 3000;
  /// Each CiA 402 transition must show in the statusword within this, ms.
  int state_ms = 1000;
  /// Re-initialisation backoff after bus-off, s (doubles up to max).
  double reinit_backoff_min_s = 0.2;
  double reinit_backoff_max_s = 5.0;
  /// Time allowed to ramp to zero on SIGTERM before disabling, s.
  double stop_s = 1.0;

  // [drive] (the same for all four)
  /// Motor turns per wheel turn.
  double gear_ratio = 100.0;
  /// Wheel radius, m.
  double wheel_radius_m = 0.16;
  /// Encoder counts per motor turn (quadcounts are four times this).
  int encoder_counts = 500;
  /// Highest wheel surface speed commanded, m/s; faster commands are
  /// clamped (and counted).
  double max_velocity_mps = 0.6;
  /// Profile acceleration / deceleration and quick-stop deceleration of the
  /// motor, rpm/s.
  uint32_t profile_acceleration_rpm_s = 10000;
  uint32_t profile_deceleration_rpm_s = 10000;
  uint32_t quickstop_deceleration_rpm_s = 20000;
  /// Expected vendor ID (0x1018:1); Maxon is 0xFB.
  uint32_t vendor_id = 0xFB;
  /// What a clean exit (SIGTERM, SIGINT) leaves the drives in, after the
  /// ramp to zero: power stage off (kDisable: the wheels are free, so on a
  /// slope a rover without brakes can roll) or quick stop active (holding
  /// torque at zero speed until the next start). Either way the heartbeat
  /// consumer is disarmed, so the drives do not fault while no bridge runs.
  enum class OnExit { kDisable, kQuickStop };
  OnExit on_exit = OnExit::kDisable;

  // [wheels], in the order FL, FR, RL, RR.
  std::array<uint8_t, kWheels> node_id{{1, 2, 3, 4}};
  /// +1 or -1: the right motors are mirrored.
  std::array<int, kWheels> direction{{1, -1, 1, -1}};

  /// Parse and validate a configuration file.
  static Config load(const std::string& path);
  /// Parse and validate configuration text (`origin` names it in errors).
  static Config parse(const std::string& text, const std::string& origin);
  /// Check ranges and consistency; throws ConfigError naming the key.
  void validate() const;
};

}  // namespace tt
