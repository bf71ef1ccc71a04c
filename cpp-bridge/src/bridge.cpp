#include "bridge.hpp"

#include <poll.h>
#include <sys/signalfd.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "can_link.hpp"
#include "startup.hpp"
#include "truetrack/drive_status_t.hpp"
#include "truetrack/fault_reset_t.hpp"
#include "truetrack/wheel_cmd_t.hpp"
#include "truetrack/wheel_state_t.hpp"
#include "units.hpp"

namespace tt {

using canopen::DriveState;
using canopen::Frame;
using canopen::NmtCommand;
using canopen::NmtState;
namespace cw = canopen::controlword;

namespace {

const char* const kWheelName[kWheels] = {"FL", "FR", "RL", "RR"};

std::string hex(uint32_t v, int digits) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%0*X", digits, v);
  return b;
}

/// The controlword that moves a drive one step toward Operation Enabled
/// (CiA 402 transitions 2, 3, 4 and 16).
uint16_t toward_enabled(DriveState s) {
  switch (s) {
    case DriveState::kSwitchOnDisabled:
      return cw::kShutdown;
    case DriveState::kReadyToSwitchOn:
      return cw::kSwitchOn;
    default:
      return cw::kEnableOperation;
  }
}

bool is_fault(DriveState s) {
  return s == DriveState::kFault || s == DriveState::kFaultReactionActive;
}

}  // namespace

Bridge::Bridge(const Config& c, CanSocket& can, LcmNode& lcm, Channels ch)
    : c_(c),
      can_(can),
      lcm_(lcm),
      ch_(std::move(ch)),
      heartbeat_(c.heartbeat_ms / 1000.0),
      backoff_(c.reinit_backoff_min_s) {
  lcm_.subscribe(ch_.wheel_cmd, 1000,
                 [this](const void* d, uint32_t n, int64_t t) { on_wheel_cmd(d, n, t); });
  lcm_.subscribe(ch_.fault_reset, 100,
                 [this](const void* d, uint32_t n, int64_t) { on_fault_reset(d, n); });
}

double Bridge::now() const {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

std::string Bridge::who(int i) const {
  return std::string("node ") + std::to_string(c_.node_id[i]) + " (" + kWheelName[i] + ")";
}

bool Bridge::tx(const Frame& f) {
  if (mode_ == Mode::kBusOff) return false;  // a bus-off controller cannot send
  if (can_.send(f)) {
    ++tx_frames_;
    last_tx_at_ = now();
    return true;
  }
  ++tx_dropped_;
  return false;
}

// ------------------------------------------------------------------ frames

void Bridge::on_frame(const Frame& f, double t) {
  ++rx_frames_;
  const uint8_t node = f.id & 0x7F;
  int i = -1;
  for (int k = 0; k < kWheels; ++k)
    if (c_.node_id[k] == node) i = k;
  if (i < 0) return;
  Wheel& w = w_[i];
  const uint16_t fn = f.id & 0x780;
  if (fn == canopen::cob::kHeartbeat) {
    if (auto s = canopen::parse_heartbeat(f)) {
      w.heartbeat_at = t;
      if (*s == NmtState::kBootUp) w.booted = true;
      if (w.nmt != *s) status_dirty_ = true;
      w.nmt = *s;
      const bool serving = mode_ != Mode::kStarting && mode_ != Mode::kBusOff;
      if (serving && *s == NmtState::kBootUp) {
        // The drive restarted (power cycle, reset): it is back at its
        // power-on configuration, disabled. Stop the others, configure it
        // again, then bring all four up.
        enter_fault(i, "boot-up message: the drive restarted; configuring it again");
        schedule_init(1 << i, 0.2);
      } else if (serving && w.lost) {
        std::fprintf(stderr,
                     "bridge: %s: heartbeat back (NMT state 0x%02X); configuring it again\n",
                     who(i).c_str(), static_cast<unsigned>(*s));
        schedule_init(1 << i, 0.05);
      }
      w.lost = false;
    }
  } else if (fn == canopen::cob::kEmcy) {
    if (auto e = canopen::parse_emcy(f)) {
      w.emcy = e->code;
      w.error_register = e->error_register;
      status_dirty_ = true;
      if (e->code != 0 && mode_ != Mode::kStarting) {
        char why[160];
        std::snprintf(why, sizeof why, "EMCY 0x%04X (%s), error register 0x%02X", e->code,
                      canopen::emcy_text(e->code), e->error_register);
        enter_fault(i, why);
      }
    }
  } else if (fn == canopen::cob::kTpdo1) {
    if (auto p = canopen::parse_tpdo1(f)) {
      const DriveState s = canopen::decode_statusword(p->statusword);
      if (s != w.state) status_dirty_ = true;
      w.statusword = p->statusword;
      w.state = s;
      w.rpm = p->velocity_rpm;
      w.current_ma = p->current_ma;
      w.fresh = true;
      w.tpdo_at = t;
      if (is_fault(s) && mode_ != Mode::kStarting && !w.faulted)
        enter_fault(i, "statusword " + hex(p->statusword, 4) + " shows " + canopen::state_name(s));
    }
  } else if (fn == canopen::cob::kTpdo2) {
    if (auto p = canopen::parse_tpdo2(f)) w.position = *p;
  } else if (fn == canopen::cob::kSdoTx && sdo_wheel_ == i) {
    if (auto r = canopen::parse_sdo_response(f, node)) {
      sdo_resp_ = *r;
      sdo_done_ = true;
    }
  }
}

void Bridge::on_error(const CanError& e, double t) {
  ++error_frames_;
  last_error_at_ = t;
  status_dirty_ = true;
  if (e.bus_off()) {
    if (mode_ != Mode::kBusOff) {
      std::fprintf(stderr,
                   "bridge: CAN bus-off on %s: transmission stopped; the drives stop "
                   "on their heartbeat consumer; re-initialising in %.1f s\n",
                   can_.iface().c_str(), backoff_);
      mode_ = Mode::kBusOff;
      fault_ = "CAN bus-off on " + can_.iface();
      next_reinit_ = t + backoff_;
    }
    bus_state_ = truetrack::drive_status_t::BUS_OFF;
  } else if (e.passive()) {
    if (bus_state_ != truetrack::drive_status_t::BUS_ERROR_PASSIVE)
      std::fprintf(stderr, "bridge: CAN controller error-passive on %s\n", can_.iface().c_str());
    if (bus_state_ != truetrack::drive_status_t::BUS_OFF)
      bus_state_ = truetrack::drive_status_t::BUS_ERROR_PASSIVE;
  } else if (e.restarted() && mode_ != Mode::kBusOff) {
    bus_state_ = truetrack::drive_status_t::BUS_ERROR_ACTIVE;
  }
}

// ------------------------------------------------------------------ LCM in

void Bridge::schedule_init(int mask, double delay_s) {
  const double at = now() + delay_s;
  if (pending_init_ == 0 || at < next_reinit_) next_reinit_ = at;
  pending_init_ |= mask;
}

void Bridge::on_wheel_cmd(const void* data, uint32_t size, int64_t recv_utime) {
  truetrack::wheel_cmd_t m{};
  if (m.decode(data, 0, static_cast<int>(size)) != static_cast<int>(size)) {
    if (bad_messages_++ % 100 == 0)
      std::fprintf(stderr,
                   "bridge: %s: a message of %u bytes does not decode as "
                   "truetrack.wheel_cmd_t (wrong fingerprint or length); ignored (%lld so far)\n",
                   ch_.wheel_cmd.c_str(), size, static_cast<long long>(bad_messages_));
    return;
  }
  for (double v : m.velocity) {
    if (!std::isfinite(v)) {
      if (cmds_rejected_++ % 100 == 0)
        std::fprintf(stderr,
                     "bridge: %s: a non-finite wheel speed; command ignored, "
                     "the command timeout still runs (%lld so far)\n",
                     ch_.wheel_cmd.c_str(), static_cast<long long>(cmds_rejected_));
      return;
    }
  }
  if (mode_ != Mode::kRunning && mode_ != Mode::kStopped) {
    ++cmds_ignored_;
    return;
  }
  ++cmds_;
  for (int i = 0; i < kWheels; ++i) {
    bool clamped = false;
    w_[i].target_rpm = wheel_to_rpm(c_, i, m.velocity[i], &clamped);
    cmds_clamped_ += clamped;
  }
  const double t = now();
  last_cmd_at_ = t;
  if (mode_ == Mode::kStopped) {
    std::fprintf(stderr, "bridge: wheel commands are back: resuming\n");
    mode_ = Mode::kRunning;
    fault_.clear();
    status_dirty_ = true;
  }
  send_rpdos(false);
  // LCM's receive time to the last frame written.
  timespec rt;
  clock_gettime(CLOCK_REALTIME, &rt);
  const int64_t now_us = static_cast<int64_t>(rt.tv_sec) * 1000000 + rt.tv_nsec / 1000;
  lat_us_[lat_n_++ % kLat] =
      static_cast<int32_t>(std::clamp<int64_t>(now_us - recv_utime, 0, 1 << 30));
}

void Bridge::on_fault_reset(const void* data, uint32_t size) {
  truetrack::fault_reset_t m{};
  if (m.decode(data, 0, static_cast<int>(size)) != static_cast<int>(size)) {
    ++bad_messages_;
    std::fprintf(stderr,
                 "bridge: %s: a message does not decode as truetrack.fault_reset_t; ignored\n",
                 ch_.fault_reset.c_str());
    return;
  }
  const int mask = m.wheel_mask & 0x0F;
  std::fprintf(stderr, "bridge: fault reset requested (wheel mask 0x%X)\n", mask);
  ++resets_;
  reinitialise(mask, 0xF, "fault reset");
}

// ------------------------------------------------------------------ running

void Bridge::send_rpdos(bool quick_stop) {
  for (int i = 0; i < kWheels; ++i) {
    Wheel& w = w_[i];
    uint16_t word;
    int32_t target = 0;
    if (w.lost) {
      // Its heartbeat is gone but it may still hear: it must never keep its
      // last target velocity.
      word = cw::kQuickStop;
    } else if (quick_stop || w.faulted || is_fault(w.state)) {
      word = w.state == DriveState::kOperationEnabled || w.state == DriveState::kQuickStopActive
                 ? cw::kQuickStop
                 : cw::kShutdown;
      if (is_fault(w.state)) word = cw::kDisableVoltage;
    } else {
      word = toward_enabled(w.state);
      if (w.state == DriveState::kOperationEnabled) target = w.target_rpm;
    }
    tx(canopen::rpdo1(c_.node_id[i], word, target));
  }
  if (c_.sync) tx(canopen::sync());
}

void Bridge::enter_fault(int i, const std::string& why) {
  Wheel& w = w_[i];
  w.faulted = true;
  const std::string text = who(i) + ": " + why;
  std::fprintf(stderr, "bridge: FAULT %s; quick-stopping the others\n", text.c_str());
  if (mode_ != Mode::kFaulted) fault_ = text;
  if (mode_ != Mode::kBusOff) mode_ = Mode::kFaulted;
  status_dirty_ = true;
  send_rpdos(true);
}

void Bridge::heartbeat_tick(double t) {
  // Bus-off: silent on purpose, so that the drives' consumers stop them.
  if (!heartbeat_.due(t) || mode_ == Mode::kBusOff) return;
  if (tx(canopen::heartbeat(c_.master_node_id, NmtState::kOperational)))
    heartbeat_.sent(t);
  else
    ++heartbeat_retries_;  // still due: the next pass of the loop, within 1 ms
}

void Bridge::housekeeping(double t) {
  heartbeat_tick(t);
  // Heartbeats of the drives.
  if (mode_ == Mode::kRunning || mode_ == Mode::kStopped || mode_ == Mode::kFaulted) {
    for (int i = 0; i < kWheels; ++i) {
      Wheel& w = w_[i];
      if (!w.lost && w.heartbeat_at > 0 && t - w.heartbeat_at > c_.drive_lost_ms / 1000.0) {
        w.lost = true;
        w.lost_at = t;
        char why[96];
        std::snprintf(why, sizeof why, "heartbeat lost (none for %.0f ms)",
                      (t - w.heartbeat_at) * 1000.0);
        enter_fault(i, why);
      }
    }
  }
  // No wheel command: quick stop.
  if (mode_ == Mode::kRunning && t - last_cmd_at_ > c_.command_s) {
    char why[96];
    std::snprintf(why, sizeof why, "no wheel command on %s for %.2f s: quick stop",
                  ch_.wheel_cmd.c_str(), c_.command_s);
    std::fprintf(stderr, "bridge: %s\n", why);
    fault_ = why;
    mode_ = Mode::kStopped;
    status_dirty_ = true;
    send_rpdos(true);
  }
  // Cycle: keep the stopped drives stopped and the feedback flowing.
  if (t >= next_cycle_) {
    next_cycle_ = t + c_.cycle_ms / 1000.0;
    if (mode_ == Mode::kStopped || mode_ == Mode::kFaulted) {
      send_rpdos(true);
      // A lost drive that has had the quick stop's time to come to rest is
      // also told NMT Stop, again each cycle until its heartbeat is back.
      for (int i = 0; i < kWheels; ++i)
        if (w_[i].lost && t - w_[i].lost_at > c_.stop_s)
          tx(canopen::nmt(NmtCommand::kStop, c_.node_id[i]));
    } else if (mode_ == Mode::kRunning && c_.sync && t - last_tx_at_ > 0.5 * c_.cycle_ms / 1000.0) {
      tx(canopen::sync());
    }
    // With SYNC, each cycle's fresh TPDOs; without it, the TPDOs come
    // only when their data change, so the last values stand and go out
    // each cycle.
    bool any = false;
    for (auto& w : w_) any |= w.fresh;
    if (any || (!c_.sync && mode_ != Mode::kBusOff)) publish_wheel_state(t);
  }
  // Bus state: back to error-active after 2 s without error frames.
  if (bus_state_ == truetrack::drive_status_t::BUS_ERROR_PASSIVE && t - last_error_at_ > 2.0) {
    bus_state_ = truetrack::drive_status_t::BUS_ERROR_ACTIVE;
    status_dirty_ = true;
  }
  // Bus-off: after the backoff, transmit again and configure every drive
  // afresh. The bridge received nothing while off the bus, so what the
  // drives did meanwhile (their heartbeat consumers' faults) is read at
  // start-up, where faults of communication only are reset.
  if (mode_ == Mode::kBusOff && t >= next_reinit_) {
    mode_ = Mode::kFaulted;
    bus_state_ = truetrack::drive_status_t::BUS_ERROR_ACTIVE;
    pending_init_ = 0xF;
  }
  // Wheels to configure again (rebooted, heartbeat back, after bus-off),
  // with backoff while it fails.
  if (pending_init_ != 0 && mode_ != Mode::kBusOff && mode_ != Mode::kStarting &&
      t >= next_reinit_) {
    const int which = pending_init_;
    pending_init_ = 0;
    reinitialise(0, which, "recovery");
    if (mode_ != Mode::kRunning) {
      backoff_ = std::min(2 * backoff_, c_.reinit_backoff_max_s);
      schedule_init(which, backoff_);
      std::fprintf(stderr, "bridge: recovery failed; next try in %.1f s\n", backoff_);
    } else {
      backoff_ = c_.reinit_backoff_min_s;
    }
  }
  if (status_dirty_ || t >= next_status_) publish_status(t);
}

void Bridge::reinitialise(int reset_mask, int which, const char* why) {
  ++reinits_;
  try {
    start(reset_mask, which);
    std::fprintf(stderr, "bridge: %s: all drives enabled again\n", why);
  } catch (const StartupError& e) {
    mode_ = Mode::kFaulted;
    fault_ = std::string(why) + " failed: " + e.what();
    std::fprintf(stderr, "bridge: %s\n", fault_.c_str());
    status_dirty_ = true;
  }
}

void Bridge::publish_wheel_state(double) {
  truetrack::wheel_state_t m;
  timespec rt;
  clock_gettime(CLOCK_REALTIME, &rt);
  m.utime = static_cast<int64_t>(rt.tv_sec) * 1000000 + rt.tv_nsec / 1000;
  for (int i = 0; i < kWheels; ++i) {
    m.velocity[i] = rpm_to_wheel(c_, i, w_[i].rpm);
    m.current[i] = w_[i].current_ma / 1000.0 * c_.direction[i];
    m.position[i] = w_[i].position * c_.direction[i];
    m.statusword[i] = static_cast<int16_t>(w_[i].statusword);
    w_[i].fresh = false;
  }
  lcm_.publish(ch_.wheel_state, m);
}

void Bridge::publish_status(double t) {
  truetrack::drive_status_t m;
  timespec rt;
  clock_gettime(CLOCK_REALTIME, &rt);
  m.utime = static_cast<int64_t>(rt.tv_sec) * 1000000 + rt.tv_nsec / 1000;
  for (int i = 0; i < kWheels; ++i) {
    const Wheel& w = w_[i];
    m.node_id[i] = static_cast<int8_t>(c_.node_id[i]);
    // A state the drive has not confirmed for three cycles is not reported
    // as if it were current. Without SYNC the TPDOs come only on a change,
    // so there the drive's heartbeat says whether the last state stands.
    const bool stale =
        c_.sync ? t - w.tpdo_at > std::max(3 * c_.cycle_ms / 1000.0, 0.1) : w.tpdo_at < 0;
    m.state[i] = static_cast<int8_t>(w.lost || stale ? DriveState::kUnknown : w.state);
    m.emcy_code[i] = static_cast<int16_t>(w.emcy);
    m.error_register[i] = static_cast<int8_t>(w.error_register);
    m.heartbeat_age[i] = w.heartbeat_at > 0 ? static_cast<float>(t - w.heartbeat_at) : -1.0f;
  }
  m.bus_state = bus_state_;
  m.tx_frames = tx_frames_;
  m.rx_frames = rx_frames_;
  m.error_frames = error_frames_;
  m.fault = fault_;
  lcm_.publish(ch_.drive_status, m);
  status_dirty_ = false;
  next_status_ = t + 1.0 / c_.status_hz;
}

void Bridge::drain_can(double t) {
  Frame f;
  CanError e;
  for (int k = 0; k < 256; ++k) {
    const auto got = can_.receive(&f, &e);
    if (got == CanSocket::Got::kNothing) return;
    if (got == CanSocket::Got::kError)
      on_error(e, t);
    else if (mode_ == Mode::kBusOff)
      // A controller that is bus-off receives nothing; a virtual bus still
      // delivers, so the frames are dropped here and nothing depends on
      // them.
      ++rx_while_bus_off_;
    else
      on_frame(f, t);
  }
}

void Bridge::run(int signal_fd) {
  pollfd fds[3] = {{can_.fd(), POLLIN, 0}, {lcm_.fd(), POLLIN, 0}, {signal_fd, POLLIN, 0}};
  for (;;) {
    const int n = ::poll(fds, 3, 1);
    if (n < 0 && errno != EINTR) throw std::runtime_error("poll failed");
    const double t = now();
    if (fds[2].revents & POLLIN) {
      signalfd_siginfo si;
      if (::read(signal_fd, &si, sizeof si) == sizeof si)
        std::fprintf(stderr, "bridge: signal %u: stopping the drives\n", si.ssi_signo);
      return;
    }
    drain_can(t);
    if (fds[1].revents & POLLIN) lcm_.drain();
    if (mode_ == Mode::kRunning && c_.sync) {
      bool all = true;
      for (auto& w : w_) all &= w.fresh || w.lost;
      if (all) publish_wheel_state(t);
    }
    housekeeping(now());
  }
}

// ------------------------------------------------------------------ start-up

void Bridge::pump(double until) {
  pollfd p{can_.fd(), POLLIN, 0};
  for (;;) {
    const double t = now();
    heartbeat_tick(t);
    drain_can(t);
    // Early only for the answer to an SDO in flight.
    if ((sdo_wheel_ >= 0 && sdo_done_) || t >= until) return;
    const int ms = static_cast<int>(std::ceil(std::min(until - t, 0.01) * 1000));
    ::poll(&p, 1, std::max(ms, 1));
  }
}

canopen::SdoResponse Bridge::sdo_exchange(int i, const Frame& request, bool write, uint32_t value,
                                          int retries) {
  const uint16_t index = static_cast<uint16_t>(request.data[1] | request.data[2] << 8);
  const uint8_t sub = request.data[3];
  const auto want =
      write ? canopen::SdoResponse::Kind::kDownloaded : canopen::SdoResponse::Kind::kUploaded;
  for (int attempt = 0; attempt <= retries; ++attempt) {
    sdo_wheel_ = i;
    sdo_done_ = false;
    tx(request);
    pump(now() + c_.sdo_ms / 1000.0);
    sdo_wheel_ = -1;
    if (!sdo_done_ || sdo_resp_.index != index || sdo_resp_.sub != sub) continue;
    if (sdo_resp_.kind == canopen::SdoResponse::Kind::kAborted) {
      char what[40];
      if (write)
        std::snprintf(what, sizeof what, "write of 0x%04X:%u = %u", index, sub, value);
      else
        std::snprintf(what, sizeof what, "read of 0x%04X:%u", index, sub);
      char b[200];
      std::snprintf(b, sizeof b, "%s: SDO %s aborted: 0x%08X %s", who(i).c_str(), what,
                    sdo_resp_.value, canopen::abort_text(sdo_resp_.value));
      throw StartupError(b);
    }
    if (sdo_resp_.kind == want) return sdo_resp_;
  }
  char b[200];
  std::snprintf(b, sizeof b, "%s: no SDO answer %s 0x%04X:%u (%d tries of %d ms)", who(i).c_str(),
                write ? "writing" : "reading", index, sub, retries + 1, c_.sdo_ms);
  throw StartupError(b);
}

uint32_t Bridge::sdo_read(int i, uint16_t index, uint8_t sub) {
  return sdo_exchange(i, canopen::sdo_upload(c_.node_id[i], index, sub), false, 0, c_.sdo_retries)
      .value;
}

void Bridge::sdo_write(int i, uint16_t index, uint8_t sub, uint32_t value, uint8_t len,
                       int retries) {
  sdo_exchange(i, canopen::sdo_download(c_.node_id[i], index, sub, value, len), true, value,
               retries < 0 ? c_.sdo_retries : retries);
}

void Bridge::sdo_write(int i, const SdoWrite& w, int retries) {
  sdo_write(i, w.index, w.sub, w.value, w.len, retries);
}

void Bridge::expect_state(int i, DriveState want, uint16_t word) {
  sdo_write(i, controlword_write(word));
  const double until = now() + c_.state_ms / 1000.0;
  DriveState s = DriveState::kUnknown;
  uint32_t sw = 0;
  while (now() < until) {
    sw = sdo_read(i, 0x6041, 0);
    s = canopen::decode_statusword(static_cast<uint16_t>(sw));
    if (s == want) {
      w_[i].state = s;
      w_[i].tpdo_at = now();
      w_[i].statusword = static_cast<uint16_t>(sw);
      return;
    }
    pump(now() + 0.005);
  }
  char b[240];
  std::snprintf(b, sizeof b,
                "%s: controlword 0x%04X did not reach \"%s\" within %d ms "
                "(statusword 0x%04X: %s)",
                who(i).c_str(), word, canopen::state_name(want), c_.state_ms, sw,
                canopen::state_name(s));
  throw StartupError(b);
}

std::vector<uint32_t> Bridge::read_errors(int i) {
  std::vector<uint32_t> h;
  const uint32_t n = sdo_read(i, 0x1003, 0);
  for (uint32_t k = 1; k <= std::min<uint32_t>(n, 254); ++k)
    h.push_back(sdo_read(i, 0x1003, static_cast<uint8_t>(k)));
  return h;
}

void Bridge::check_interface() {
  const LinkInfo l = query_link(can_.iface());
  const LinkVerdict v = judge_link(can_.iface(), l, c_);
  if (!v.error.empty()) throw StartupError(v.error);
  if (!v.warning.empty()) std::fprintf(stderr, "bridge: warning: %s\n", v.warning.c_str());
  if (l.kind == "can")
    std::fprintf(stderr, "bridge: %s: CAN controller at %u bit/s, restart-ms %lld\n",
                 can_.iface().c_str(), l.bitrate, static_cast<long long>(l.restart_ms));
}

void Bridge::init_node(int i, bool reset_fault) {
  const uint8_t id = c_.node_id[i];
  Wheel& w = w_[i];
  // 1. Reset communication, wait for the boot-up message.
  w.booted = false;
  tx(canopen::nmt(NmtCommand::kResetCommunication, id));
  const double until = now() + c_.bootup_ms / 1000.0;
  while (!w.booted && now() < until) pump(std::min(until, now() + 0.01));
  if (!w.booted)
    throw StartupError(who(i) + ": no boot-up message (" + hex(0x700u + id, 3) + ") within " +
                       std::to_string(c_.bootup_ms) + " ms of NMT reset communication: is it " +
                       "powered, on this bus, at this node ID and bit rate?");
  // 2. Identity, units and limits.
  const uint32_t type = sdo_read(i, 0x1000, 0);
  if ((type & 0xFFFF) != 402)
    throw StartupError(who(i) + ": device type " + hex(type, 8) + " is not a CiA 402 drive");
  const uint32_t vendor = sdo_read(i, 0x1018, 1);
  if (vendor != c_.vendor_id)
    throw StartupError(who(i) + ": vendor ID " + hex(vendor, 8) + ", expected " +
                       hex(c_.vendor_id, 8) + " (drive.vendor_id)");
  const uint32_t product = sdo_read(i, 0x1018, 2);
  DriveLimits lim;
  lim.velocity_notation = static_cast<int8_t>(sdo_read(i, 0x608B, 0));
  lim.velocity_dimension = static_cast<uint8_t>(sdo_read(i, 0x608C, 0));
  lim.max_acceleration = sdo_read(i, 0x60C5, 0);
  lim.max_motor_speed = sdo_read(i, 0x6410, 4);
  if (auto why = limits_problem(c_, lim)) throw StartupError(who(i) + ": " + *why);
  // 3. Error state. The bridge clears the error history after each start,
  // so what it holds now happened since.
  const uint32_t reg = sdo_read(i, 0x1001, 0);
  w.error_register = static_cast<uint8_t>(reg);
  const auto sw = static_cast<uint16_t>(sdo_read(i, 0x6041, 0));
  const std::vector<uint32_t> errors = read_errors(i);
  const bool in_fault = is_fault(canopen::decode_statusword(sw));
  const FaultAction act = classify_fault(in_fault, static_cast<uint8_t>(reg), errors);
  if (!errors.empty())
    std::fprintf(stderr, "bridge: %s: error history since the last start: %s\n", who(i).c_str(),
                 describe_errors(errors).c_str());
  if (act != FaultAction::kNone) {
    char b[400];
    std::snprintf(b, sizeof b, "%s is in Fault: error register 0x%02X, errors %s", who(i).c_str(),
                  reg, describe_errors(errors).c_str());
    if (act == FaultAction::kNeedsReset && !reset_fault)
      throw DriveFaultError(std::string(b) + "; publish truetrack.fault_reset_t on " +
                            ch_.fault_reset + " or start the bridge with --reset-faults");
    if (act == FaultAction::kAutoReset) {
      ++auto_resets_;
      std::fprintf(stderr,
                   "bridge: %s; communication faults only (the bridge's absence or the bus "
                   "caused them): resetting\n",
                   b);
    } else {
      std::fprintf(stderr, "bridge: %s: resetting as asked\n", b);
    }
    pump(now() + 0.02);  // let a fault reaction finish
    sdo_write(i, controlword_write(cw::kDisableVoltage));
    expect_state(i, DriveState::kSwitchOnDisabled, cw::kFaultReset);
  }
  // 4. PDOs, mode, limits and heartbeats; the PDO mappings read back.
  const std::vector<SdoWrite> writes = configuration_writes(c_, id);
  for (const SdoWrite& x : writes) sdo_write(i, x);
  for (size_t k = 0; k < writes.size(); ++k) {
    const SdoWrite& x = writes[k];
    if (!is_mapping(x)) continue;
    bool last = true;  // only the final value written to each entry
    for (size_t j = k + 1; j < writes.size(); ++j)
      last &= !(writes[j].index == x.index && writes[j].sub == x.sub);
    if (last && sdo_read(i, x.index, x.sub) != x.value)
      throw StartupError(who(i) + ": PDO mapping " + hex(x.index, 4) + ":" + std::to_string(x.sub) +
                         " does not read back as written");
  }
  const uint32_t mode = sdo_read(i, 0x6061, 0);
  if (mode != 3)
    throw StartupError(who(i) + ": modes of operation display is " + std::to_string(mode) +
                       ", not 3 (profile velocity)");
  w = Wheel{};
  w.heartbeat_at = now();
  std::fprintf(stderr, "bridge: %s configured (vendor %s, product 0x%08X)\n", who(i).c_str(),
               hex(vendor, 8).c_str(), product);
}

void Bridge::start(int reset_mask, int which) {
  // A drive whose heartbeat is still missing and that is not being
  // configured now would be enabled unheard, and sent the planner's speed:
  // the recovery waits for it (its heartbeat's return schedules it).
  for (int i = 0; i < kWheels; ++i)
    if (w_[i].lost && !((which >> i) & 1))
      throw StartupError(who(i) +
                         ": heartbeat still lost; the others stay stopped until it is back");
  mode_ = Mode::kStarting;
  fault_.clear();
  for (int i = 0; i < kWheels; ++i)
    if ((which >> i) & 1) init_node(i, (reset_mask >> i) & 1);
  // NMT start, then the CiA 402 enable sequence with the statusword checked
  // at each step.
  for (int i = 0; i < kWheels; ++i)
    if ((which >> i) & 1) tx(canopen::nmt(NmtCommand::kStart, c_.node_id[i]));
  pump(now() + 0.01);
  for (int i = 0; i < kWheels; ++i) {
    // From wherever it is (quick stop active, say), first to Switch On
    // Disabled: Shutdown is not a valid transition from every state.
    expect_state(i, DriveState::kSwitchOnDisabled, cw::kDisableVoltage);
    expect_state(i, DriveState::kReadyToSwitchOn, cw::kShutdown);
    expect_state(i, DriveState::kSwitchedOn, cw::kSwitchOn);
    expect_state(i, DriveState::kOperationEnabled, cw::kEnableOperation);
    w_[i].target_rpm = 0;
    w_[i].faulted = false;
    w_[i].lost = false;
  }
  // Errors from here on are this run's.
  for (int i = 0; i < kWheels; ++i)
    if ((which >> i) & 1) sdo_write(i, clear_errors_write());
  mode_ = Mode::kRunning;
  last_cmd_at_ = now();
  status_dirty_ = true;
  std::fprintf(stderr,
               "bridge: all four drives in Operation Enabled, profile velocity mode; heartbeat "
               "%d ms, the drives stop %d ms after the last (%d may be missed)\n",
               c_.heartbeat_ms, c_.consumer_heartbeat_ms,
               (c_.consumer_heartbeat_ms - 1) / c_.heartbeat_ms - 1);
}

void Bridge::hold_faulted(const std::string& why) {
  mode_ = Mode::kFaulted;
  fault_ = why;
  status_dirty_ = true;
}

void Bridge::stop() {
  if (mode_ == Mode::kBusOff) return;
  // Zero velocity with the profile deceleration (drives that are enabled
  // stay enabled while they ramp down; no other drive is enabled).
  for (auto& w : w_) w.target_rpm = 0;
  const double until = now() + c_.stop_s;
  while (now() < until) {
    for (int i = 0; i < kWheels; ++i) {
      const bool on = w_[i].state == DriveState::kOperationEnabled;
      tx(canopen::rpdo1(c_.node_id[i], on ? cw::kEnableOperation : cw::kDisableVoltage, 0));
    }
    if (c_.sync) tx(canopen::sync());
    pump(now() + c_.cycle_ms / 1000.0);
    publish_wheel_state(now());
    bool still = false;
    for (const auto& w : w_) still |= !w.lost && std::abs(w.rpm) > 1;
    if (!still) break;
  }
  // Then what drive.on_exit asks: power stage off, or quick stop held.
  const bool hold = c_.on_exit == Config::OnExit::kQuickStop;
  for (int i = 0; i < kWheels; ++i) {
    const bool on =
        w_[i].state == DriveState::kOperationEnabled || w_[i].state == DriveState::kQuickStopActive;
    tx(canopen::rpdo1(c_.node_id[i], hold && on ? cw::kQuickStop : cw::kDisableVoltage, 0));
  }
  if (c_.sync) tx(canopen::sync());
  pump(now() + 2 * c_.cycle_ms / 1000.0);
  publish_wheel_state(now());  // the last measured speeds, after the ramp
  // Disarm the heartbeat consumers: CiA 301 keeps them running in NMT
  // Stopped, and a drive that faults on the bridge's silence would need a
  // reset at the next start. One try each, so that a dead drive does not
  // hold up the exit.
  int disarmed = 0;
  for (int i = 0; i < kWheels; ++i) {
    try {
      sdo_write(i, disarm_heartbeat_write(), 0);
      ++disarmed;
    } catch (const StartupError& e) {
      std::fprintf(stderr, "bridge: %s (its heartbeat consumer stays armed)\n", e.what());
    }
  }
  for (int i = 0; i < kWheels; ++i) tx(canopen::nmt(NmtCommand::kStop, c_.node_id[i]));
  std::fprintf(stderr,
               "bridge: drives at zero velocity, %s, %d of 4 heartbeat consumers disarmed, NMT "
               "stopped\n",
               hold ? "quick stop held" : "disabled", disarmed);
}

void Bridge::report() const {
  std::fprintf(stderr,
               "bridge: %lld commands (%lld rejected, %lld clamped, %lld while not running), "
               "%lld undecodable messages, %lld frames sent (%lld dropped), %lld received, "
               "%lld error frames, %lld fault resets, %lld re-initialisations, %lld automatic "
               "resets of communication faults, %lld heartbeats retried, %lld frames dropped "
               "while bus-off\n",
               static_cast<long long>(cmds_), static_cast<long long>(cmds_rejected_),
               static_cast<long long>(cmds_clamped_), static_cast<long long>(cmds_ignored_),
               static_cast<long long>(bad_messages_), static_cast<long long>(tx_frames_),
               static_cast<long long>(tx_dropped_), static_cast<long long>(rx_frames_),
               static_cast<long long>(error_frames_), static_cast<long long>(resets_),
               static_cast<long long>(reinits_), static_cast<long long>(auto_resets_),
               static_cast<long long>(heartbeat_retries_),
               static_cast<long long>(rx_while_bus_off_));
  const int n = static_cast<int>(std::min<int64_t>(lat_n_, kLat));
  if (n > 0) {
    std::vector<int32_t> v(lat_us_.begin(), lat_us_.begin() + n);
    std::sort(v.begin(), v.end());
    std::fprintf(stderr,
                 "bridge: LCM receive to last CAN frame written: n=%d median %d us, p99 %d us, "
                 "max %d us\n",
                 n, v[n / 2], v[std::min(n - 1, n * 99 / 100)], v[n - 1]);
  }
}

}  // namespace tt
