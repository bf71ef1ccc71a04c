// A move-only owner of a raw SocketCAN socket bound to one interface, with
// error frames enabled. Failure happens at construction.
#pragma once

#include <cstdint>
#include <string>

#include "canopen.hpp"

namespace tt {

/// What the controller reported in an error frame (linux/can/error.h).
struct CanError {
  uint32_t class_bits = 0;  // CAN_ERR_* in the identifier
  uint8_t controller = 0;   // data[1]: CAN_ERR_CRTL_*
  bool bus_off() const;
  bool passive() const;
  bool restarted() const;
};

class CanSocket {
 public:
  /// Open and bind a CAN_RAW socket on `iface`; throws std::system_error
  /// naming the interface.
  explicit CanSocket(const std::string& iface);
  ~CanSocket();
  CanSocket(CanSocket&& o) noexcept;
  CanSocket& operator=(CanSocket&& o) noexcept;
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;

  int fd() const { return fd_; }
  const std::string& iface() const { return iface_; }

  /// Send a frame without blocking. False when the transmit queue is full
  /// (ENOBUFS, EAGAIN); throws on any other error.
  bool send(const canopen::Frame& f);

  enum class Got { kNothing, kFrame, kError };
  /// Receive one frame without blocking.
  Got receive(canopen::Frame* f, CanError* e);

 private:
  int fd_ = -1;
  std::string iface_;
};

}  // namespace tt
