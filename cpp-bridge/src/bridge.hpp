// The bridge: brings four EPOS2 drives up over CANopen, turns wheel
// commands into RPDOs and TPDOs into wheel states, and keeps the fail-safes.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "can_socket.hpp"
#include "canopen.hpp"
#include "config.hpp"
#include "heartbeat.hpp"
#include "lcm_node.hpp"
#include "startup.hpp"

namespace tt {

/// A start-up step failed; what() names the node, the step and the cause.
class StartupError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A drive is in a Fault that needs a person (not a communication fault
/// the bridge's absence caused): the bridge stays up, reports it and waits
/// for a fault_reset_t (or a restart with --reset-faults).
class DriveFaultError : public StartupError {
 public:
  using StartupError::StartupError;
};

/// LCM channel names.
struct Channels {
  std::string wheel_cmd = "ROVER_WHEEL_CMD";
  std::string wheel_state = "ROVER_WHEEL_STATE";
  std::string drive_status = "ROVER_DRIVE_STATUS";
  std::string fault_reset = "ROVER_FAULT_RESET";
};

class Bridge {
 public:
  Bridge(const Config& c, CanSocket& can, LcmNode& lcm, Channels ch);
  Bridge(const Bridge&) = delete;
  Bridge& operator=(const Bridge&) = delete;

  /// Check the CAN interface (netlink): throws StartupError when it
  /// contradicts the configuration; prints a warning for lesser problems.
  void check_interface();
  /// Bring every drive to Operation Enabled at zero velocity, configuring
  /// the wheels in `which` (bit i: wheel i) from scratch first. Throws
  /// StartupError. A drive in Fault with communication errors only is
  /// reset (and the codes logged); wheels in `reset_mask` are reset from
  /// any fault; any other fault is a DriveFaultError.
  void start(int reset_mask, int which = 0xF);
  /// After a DriveFaultError: serve (heartbeat, status) with the drives
  /// held, until a fault_reset_t brings them up.
  void hold_faulted(const std::string& why);
  /// Serve until `signal_fd` (a signalfd) is readable. Returns when asked
  /// to stop.
  void run(int signal_fd);
  /// Ramp to zero, disable (or hold quick stop: drive.on_exit), disarm
  /// the drives' heartbeat consumers, NMT stop.
  void stop();
  /// Print counters and the command-to-CAN latency.
  void report() const;

 private:
  enum class Mode { kStarting, kRunning, kStopped, kFaulted, kBusOff };
  struct Wheel {
    canopen::DriveState state = canopen::DriveState::kUnknown;
    uint16_t statusword = 0;
    int32_t rpm = 0;
    int16_t current_ma = 0;
    int32_t position = 0;
    double heartbeat_at = -1;
    /// When the drive last reported its statusword (TPDO1 or SDO), s.
    double tpdo_at = -1;
    canopen::NmtState nmt = canopen::NmtState::kBootUp;
    bool booted = false;
    uint16_t emcy = 0;
    uint8_t error_register = 0;
    bool fresh = false;
    bool lost = false;
    /// When the heartbeat was found lost, s.
    double lost_at = -1;
    bool faulted = false;
    int32_t target_rpm = 0;
  };

  double now() const;
  bool tx(const canopen::Frame& f);
  void on_frame(const canopen::Frame& f, double t);
  void on_error(const CanError& e, double t);
  /// Handle what waits on the CAN socket: at most 256 frames or errors a
  /// call, so that a flooded bus cannot starve the rest of the loop.
  void drain_can(double t);
  void on_wheel_cmd(const void* data, uint32_t size, int64_t recv_utime);
  void on_fault_reset(const void* data, uint32_t size);
  void housekeeping(double t);
  void heartbeat_tick(double t);
  /// RPDOs to all drives (each with a controlword that moves it toward the
  /// wanted state), then SYNC if configured.
  void send_rpdos(bool quick_stop);
  void enter_fault(int wheel, const std::string& why);
  void publish_status(double t);
  void publish_wheel_state(double t);
  void reinitialise(int reset_mask, int which, const char* why);
  /// Schedule a re-initialisation of the wheels in `mask` after `delay_s`.
  void schedule_init(int mask, double delay_s);

  // Start-up helpers (blocking, with the CAN socket still served).
  void pump(double until);
  /// One expedited SDO request with retries; throws StartupError on an
  /// abort (decoded) or no answer.
  canopen::SdoResponse sdo_exchange(int wheel, const canopen::Frame& request, bool write,
                                    uint32_t value, int retries);
  uint32_t sdo_read(int wheel, uint16_t index, uint8_t sub);
  void sdo_write(int wheel, uint16_t index, uint8_t sub, uint32_t value, uint8_t len,
                 int retries = -1);
  void sdo_write(int wheel, const SdoWrite& w, int retries = -1);
  void init_node(int wheel, bool reset_fault);
  std::vector<uint32_t> read_errors(int wheel);
  void expect_state(int wheel, canopen::DriveState want, uint16_t cw);
  std::string who(int wheel) const;

  const Config& c_;
  CanSocket& can_;
  LcmNode& lcm_;
  Channels ch_;
  std::array<Wheel, kWheels> w_{};
  Mode mode_ = Mode::kStarting;
  int8_t bus_state_ = 0;
  std::string fault_;
  double last_cmd_at_ = -1;
  double last_tx_at_ = -1;
  double next_status_ = 0;
  double next_cycle_ = 0;
  double last_error_at_ = -1;
  double next_reinit_ = -1;
  HeartbeatClock heartbeat_;
  double backoff_;
  /// Wheels waiting to be configured again (rebooted, back after a lost
  /// heartbeat, after bus-off).
  int pending_init_ = 0;
  bool status_dirty_ = true;
  // SDO exchange in flight (start-up only).
  int sdo_wheel_ = -1;
  bool sdo_done_ = false;
  canopen::SdoResponse sdo_resp_{};
  // Counters.
  int64_t tx_frames_ = 0, rx_frames_ = 0, error_frames_ = 0, tx_dropped_ = 0;
  int64_t cmds_ = 0, cmds_rejected_ = 0, cmds_clamped_ = 0, cmds_ignored_ = 0;
  int64_t bad_messages_ = 0, resets_ = 0, reinits_ = 0, auto_resets_ = 0;
  int64_t heartbeat_retries_ = 0, rx_while_bus_off_ = 0;
  // Command-to-last-frame latency, µs, a fixed ring (no allocation).
  static constexpr int kLat = 8192;
  std::array<int32_t, kLat> lat_us_{};
  int64_t lat_n_ = 0;
};

}  // namespace tt
