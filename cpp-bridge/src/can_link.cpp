#include "can_link.hpp"

#include <linux/can/netlink.h>
#include <linux/if_link.h>
#include <linux/netlink.h>
#include <linux/rtnetlink.h>
#include <net/if.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <system_error>

namespace tt {
namespace {

/// Walk the rtattr list in [p, p + len), calling f(type, data, size).
template <class F>
void attrs(const uint8_t* p, size_t len, F f) {
  while (len >= sizeof(rtattr)) {
    rtattr a;
    std::memcpy(&a, p, sizeof a);
    if (a.rta_len < sizeof(rtattr) || a.rta_len > len) return;
    f(a.rta_type & ~NLA_F_NESTED, p + RTA_LENGTH(0), a.rta_len - RTA_LENGTH(0));
    const size_t step = RTA_ALIGN(a.rta_len);
    if (step >= len) return;
    p += step;
    len -= step;
  }
}

uint32_t u32_at(const uint8_t* p) {
  uint32_t v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

}  // namespace

std::optional<LinkInfo> parse_link(const uint8_t* buf, size_t len) {
  if (len < NLMSG_LENGTH(sizeof(ifinfomsg))) return std::nullopt;
  nlmsghdr h;
  std::memcpy(&h, buf, sizeof h);
  if (h.nlmsg_type != RTM_NEWLINK || h.nlmsg_len > len ||
      h.nlmsg_len < NLMSG_LENGTH(sizeof(ifinfomsg)))
    return std::nullopt;
  ifinfomsg ifi;
  std::memcpy(&ifi, buf + NLMSG_LENGTH(0), sizeof ifi);
  LinkInfo l;
  l.up = (ifi.ifi_flags & IFF_UP) != 0;
  const size_t off = NLMSG_LENGTH(sizeof(ifinfomsg));
  attrs(buf + off, h.nlmsg_len - off, [&](unsigned type, const uint8_t* d, size_t n) {
    if (type != IFLA_LINKINFO) return;
    attrs(d, n, [&](unsigned t2, const uint8_t* d2, size_t n2) {
      if (t2 == IFLA_INFO_KIND) {
        l.kind.assign(reinterpret_cast<const char*>(d2),
                      strnlen(reinterpret_cast<const char*>(d2), n2));
      } else if (t2 == IFLA_INFO_DATA) {
        attrs(d2, n2, [&](unsigned t3, const uint8_t* d3, size_t n3) {
          if (t3 == IFLA_CAN_BITTIMING && n3 >= sizeof(uint32_t)) l.bitrate = u32_at(d3);
          if (t3 == IFLA_CAN_STATE && n3 >= sizeof(uint32_t))
            l.state = static_cast<int>(u32_at(d3));
          if (t3 == IFLA_CAN_RESTART_MS && n3 >= sizeof(uint32_t)) l.restart_ms = u32_at(d3);
        });
      }
    });
  });
  return l;
}

LinkInfo query_link(const std::string& iface) {
  const unsigned index = if_nametoindex(iface.c_str());
  if (index == 0)
    throw std::system_error(errno, std::generic_category(), "no network interface " + iface);
  const int fd = ::socket(AF_NETLINK, SOCK_RAW | SOCK_CLOEXEC, NETLINK_ROUTE);
  if (fd < 0) throw std::system_error(errno, std::generic_category(), "netlink socket");
  struct {
    nlmsghdr h;
    ifinfomsg i;
  } req{};
  req.h.nlmsg_len = NLMSG_LENGTH(sizeof(ifinfomsg));
  req.h.nlmsg_type = RTM_GETLINK;
  req.h.nlmsg_flags = NLM_F_REQUEST;
  req.h.nlmsg_seq = 1;
  req.i.ifi_family = AF_UNSPEC;
  req.i.ifi_index = static_cast<int>(index);
  if (::send(fd, &req, req.h.nlmsg_len, 0) < 0) {
    const int e = errno;
    ::close(fd);
    throw std::system_error(e, std::generic_category(), "netlink RTM_GETLINK for " + iface);
  }
  alignas(nlmsghdr) uint8_t buf[16384];
  timeval tv{1, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
  const int e = errno;
  ::close(fd);
  if (n < 0) throw std::system_error(e, std::generic_category(), "netlink reply for " + iface);
  auto l = parse_link(buf, static_cast<size_t>(n));
  if (!l)
    throw std::system_error(EPROTO, std::generic_category(),
                            "netlink: no link description for " + iface);
  return *l;
}

LinkVerdict judge_link(const std::string& iface, const LinkInfo& l, const Config& c) {
  LinkVerdict v;
  const std::string setup = "ip link set " + iface + " type can bitrate " +
                            std::to_string(c.bitrate) + " restart-ms 100 && ip link set " + iface +
                            " up";
  if (!l.up) {
    v.error = iface + " is down: " + (l.kind == "vcan" ? "ip link set " + iface + " up" : setup);
    return v;
  }
  if (l.kind != "can") {
    if (l.kind == "vcan")
      v.warning = iface + " is a virtual CAN bus (vcan): no bit rate, no bus errors";
    else
      v.warning = iface + " is not a CAN controller (kind \"" + l.kind + "\")";
    return v;
  }
  if (l.bitrate != 0 && l.bitrate != static_cast<uint32_t>(c.bitrate)) {
    v.error = iface + " runs at " + std::to_string(l.bitrate) + " bit/s but bus.bitrate is " +
              std::to_string(c.bitrate) + " (the drives' 0x2001 must match too): ip link set " +
              iface + " down && " + setup;
    return v;
  }
  if (l.state == 4) {
    v.error = iface + " is stopped: " + setup;
    return v;
  }
  if (l.state == 3)
    v.warning =
        iface + " is bus-off" +
        (l.restart_ms == 0 ? " and restart-ms is 0: ip link set " + iface + " type can restart"
                           : std::string(": waiting for the controller's restart"));
  else if (l.restart_ms == 0)
    v.warning = iface +
                " has restart-ms 0: after a bus-off it stays off until restarted by "
                "hand; set restart-ms 100 (" +
                setup + ")";
  return v;
}

}  // namespace tt
