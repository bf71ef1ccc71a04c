#include "can_socket.hpp"

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <system_error>
#include <utility>

namespace tt {

bool CanError::bus_off() const {
  return (class_bits & CAN_ERR_BUSOFF) != 0;
}
bool CanError::passive() const {
  return (class_bits & CAN_ERR_CRTL) != 0 &&
         (controller & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0;
}
bool CanError::restarted() const {
  return (class_bits & CAN_ERR_RESTARTED) != 0;
}

CanSocket::CanSocket(const std::string& iface) : iface_(iface) {
  if (iface.size() >= IFNAMSIZ)
    throw std::system_error(EINVAL, std::generic_category(),
                            "CAN interface name too long: " + iface);
  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd_ < 0)
    throw std::system_error(errno, std::generic_category(),
                            "socket(PF_CAN) failed: does this kernel have CAN (can, can-raw)?");
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, iface.c_str(), IFNAMSIZ - 1);
  if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) {
    const int e = errno;
    ::close(fd_);
    throw std::system_error(e, std::generic_category(), "no CAN interface " + iface);
  }
  can_err_mask_t mask = CAN_ERR_MASK;
  ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof mask);
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) {
    const int e = errno;
    ::close(fd_);
    throw std::system_error(e, std::generic_category(), "bind to " + iface);
  }
}

CanSocket::~CanSocket() {
  if (fd_ >= 0) ::close(fd_);
}

CanSocket::CanSocket(CanSocket&& o) noexcept
    : fd_(std::exchange(o.fd_, -1)), iface_(std::move(o.iface_)) {}

CanSocket& CanSocket::operator=(CanSocket&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(o.fd_, -1);
    iface_ = std::move(o.iface_);
  }
  return *this;
}

bool CanSocket::send(const canopen::Frame& f) {
  can_frame cf{};
  cf.can_id = f.id & CAN_SFF_MASK;
  cf.can_dlc = f.len;
  std::memcpy(cf.data, f.data.data(), 8);
  const ssize_t n = ::write(fd_, &cf, sizeof cf);
  if (n == static_cast<ssize_t>(sizeof cf)) return true;
  if (n < 0 && (errno == ENOBUFS || errno == EAGAIN)) return false;
  throw std::system_error(errno, std::generic_category(), "write to " + iface_);
}

CanSocket::Got CanSocket::receive(canopen::Frame* f, CanError* e) {
  can_frame cf{};
  const ssize_t n = ::read(fd_, &cf, sizeof cf);
  if (n < 0) {
    if (errno == EAGAIN || errno == EINTR) return Got::kNothing;
    throw std::system_error(errno, std::generic_category(), "read from " + iface_);
  }
  if (n != static_cast<ssize_t>(sizeof cf)) return Got::kNothing;
  if (cf.can_id & CAN_ERR_FLAG) {
    e->class_bits = cf.can_id & CAN_ERR_MASK;
    e->controller = cf.data[1];
    return Got::kError;
  }
  if (cf.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG)) return Got::kNothing;
  f->id = static_cast<uint16_t>(cf.can_id & CAN_SFF_MASK);
  f->len = cf.can_dlc > 8 ? 8 : cf.can_dlc;
  std::memcpy(f->data.data(), cf.data, 8);
  for (int i = f->len; i < 8; ++i) f->data[i] = 0;
  return Got::kFrame;
}

}  // namespace tt
