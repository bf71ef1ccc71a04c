// The CAN interface as the kernel reports it over rtnetlink: up or down,
// kind (can, vcan), bit rate, controller state and restart-ms, so that the
// bridge can refuse to start on an interface that contradicts its
// configuration, and say what fixes it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

#include "config.hpp"

namespace tt {

struct LinkInfo {
  bool up = false;
  /// "can" for a real controller, "vcan" for a virtual bus; empty if the
  /// kernel did not say.
  std::string kind;
  /// Bit rate, bit/s (0: not reported, as on vcan).
  uint32_t bitrate = 0;
  /// enum can_state: 0 error-active, 1 warning, 2 passive, 3 bus-off,
  /// 4 stopped, 5 sleeping; -1 not reported.
  int state = -1;
  /// Automatic restart after bus-off, ms (0: off); -1 not reported.
  int64_t restart_ms = -1;
};

/// Decode an RTM_NEWLINK message (nlmsghdr, ifinfomsg, attributes).
/// nullopt if the buffer is not one.
std::optional<LinkInfo> parse_link(const uint8_t* buf, size_t len);

/// Ask the kernel about `iface`; throws std::system_error on failure.
LinkInfo query_link(const std::string& iface);

/// What is wrong with the interface for this configuration.
struct LinkVerdict {
  /// Problems that prevent a safe start (each with the command that
  /// fixes it); empty if none.
  std::string error;
  /// Worth a warning, not a refusal.
  std::string warning;
};
LinkVerdict judge_link(const std::string& iface, const LinkInfo& l, const Config& c);

}  // namespace tt
