// The bridge's start-up against the drive's published object dictionary:
// every (index, sub-index, size) the bridge writes exists in the committed
// EDS, is writable, has that size and a value within the EDS limits, and
// every object it maps into a PDO may be mapped in that direction. Then the
// start-up decisions (units and limits, which faults reset themselves) and
// the netlink decoding of the CAN interface, on hand-built cases.
#include <linux/can/netlink.h>
#include <linux/if_link.h>
#include <linux/netlink.h>
#include <linux/rtnetlink.h>
#include <net/if.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "can_link.hpp"
#include "check.hpp"
#include "config.hpp"
#include "heartbeat.hpp"
#include "startup.hpp"

namespace {

// A small EDS reader of the test's own (CiA 306 sections and keys), so
// that the check shares no code with the emulator's parser.
struct EdsEntry {
  int type = 0;
  std::string access;
  bool has_low = false, has_high = false;
  long long low = 0, high = 0;
  bool pdo = false;
};

std::string lower(std::string s) {
  for (auto& ch : s) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return s;
}

long long num(const std::string& v) {
  return std::stoll(v, nullptr, 0);
}

std::map<std::pair<int, int>, EdsEntry> read_eds(const std::string& path) {
  std::ifstream in(path);
  std::map<std::string, std::map<std::string, std::string>> sec;
  std::string line, cur;
  while (std::getline(in, line)) {
    line = line.substr(0, line.find(';'));
    while (!line.empty() && std::isspace(static_cast<unsigned char>(line.back()))) line.pop_back();
    if (line.empty()) continue;
    if (line[0] == '[') {
      cur = lower(line.substr(1, line.find(']') - 1));
      sec[cur];
      continue;
    }
    const auto eq = line.find('=');
    if (eq != std::string::npos) sec[cur][lower(line.substr(0, eq))] = line.substr(eq + 1);
  }
  std::map<std::pair<int, int>, EdsEntry> out;
  for (auto& [name, keys] : sec) {
    if (name.size() < 4 || !std::isxdigit(static_cast<unsigned char>(name[0]))) continue;
    if (!keys.count("datatype")) continue;  // an ARRAY or RECORD header
    const int index = std::stoi(name.substr(0, 4), nullptr, 16);
    const auto p = name.find("sub");
    const int sub = p == std::string::npos ? 0 : std::stoi(name.substr(p + 3), nullptr, 16);
    EdsEntry e;
    e.type = static_cast<int>(num(keys["datatype"]));
    e.access = lower(keys["accesstype"]);
    if (keys.count("lowlimit")) e.has_low = true, e.low = num(keys["lowlimit"]);
    if (keys.count("highlimit")) e.has_high = true, e.high = num(keys["highlimit"]);
    e.pdo = keys.count("pdomapping") && num(keys["pdomapping"]) != 0;
    out[{index, sub}] = e;
  }
  return out;
}

int size_of(int type) {
  switch (type) {
    case 1:
    case 2:
    case 5:
      return 1;
    case 3:
    case 6:
      return 2;
    case 4:
    case 7:
      return 4;
    default:
      return 0;
  }
}

bool writable(const std::string& a) {
  return a == "rw" || a == "wo" || a == "rww" || a == "rwr";
}

long long as_number(int type, uint32_t v) {
  switch (type) {
    case 2:
      return static_cast<int8_t>(v);
    case 3:
      return static_cast<int16_t>(v);
    case 4:
      return static_cast<int32_t>(v);
    default:
      return v;
  }
}

int check_writes_against(const std::map<std::pair<int, int>, EdsEntry>& od, const tt::Config& c) {
  int checked = 0;
  for (uint8_t node : c.node_id) {
    auto writes = tt::configuration_writes(c, node);
    const auto more = tt::other_writes();
    writes.insert(writes.end(), more.begin(), more.end());
    for (const auto& w : writes) {
      const auto it = od.find({w.index, w.sub});
      if (it == od.end()) {
        std::fprintf(stderr, "node %u writes 0x%04X:%u, which the EDS does not have\n", node,
                     w.index, w.sub);
        CHECK(false);
        continue;
      }
      const EdsEntry& e = it->second;
      CHECK(writable(e.access));
      CHECK(size_of(e.type) == w.len);
      const long long v = as_number(e.type, w.value);
      CHECK(!e.has_low || v >= e.low);
      CHECK(!e.has_high || v <= e.high);
      // Objects mapped into PDOs: mappable, of that size, RPDO entries
      // writable.
      if (tt::is_mapping(w) && w.sub > 0) {
        const int idx = static_cast<int>(w.value >> 16),
                  sub = static_cast<int>((w.value >> 8) & 0xFF);
        const auto t = od.find({idx, sub});
        CHECK(t != od.end());
        if (t != od.end()) {
          CHECK(t->second.pdo);
          CHECK(static_cast<int>(w.value & 0xFF) == 8 * size_of(t->second.type));
          if (w.index < 0x1800) CHECK(writable(t->second.access));
        }
      }
      ++checked;
    }
  }
  return checked;
}

std::vector<uint8_t> link_message(unsigned flags, const char* kind, uint32_t bitrate,
                                  uint32_t state, uint32_t restart_ms) {
  std::vector<uint8_t> b(NLMSG_LENGTH(sizeof(ifinfomsg)), 0);
  auto attr = [](std::vector<uint8_t>& v, unsigned short type, const void* data, size_t n) {
    const size_t at = v.size();
    rtattr a{static_cast<unsigned short>(RTA_LENGTH(n)), type};
    v.resize(at + RTA_ALIGN(RTA_LENGTH(n)), 0);
    std::memcpy(v.data() + at, &a, sizeof a);
    if (n) std::memcpy(v.data() + at + RTA_LENGTH(0), data, n);
  };
  std::vector<uint8_t> data;
  can_bittiming bt{};
  bt.bitrate = bitrate;
  if (bitrate) attr(data, IFLA_CAN_BITTIMING, &bt, sizeof bt);
  attr(data, IFLA_CAN_STATE, &state, sizeof state);
  attr(data, IFLA_CAN_RESTART_MS, &restart_ms, sizeof restart_ms);
  std::vector<uint8_t> info;
  attr(info, IFLA_INFO_KIND, kind, std::strlen(kind) + 1);
  attr(info, IFLA_INFO_DATA | NLA_F_NESTED, data.data(), data.size());
  attr(b, IFLA_LINKINFO | NLA_F_NESTED, info.data(), info.size());
  nlmsghdr h{};
  h.nlmsg_len = static_cast<uint32_t>(b.size());
  h.nlmsg_type = RTM_NEWLINK;
  std::memcpy(b.data(), &h, sizeof h);
  ifinfomsg ifi{};
  ifi.ifi_flags = flags;
  std::memcpy(b.data() + NLMSG_LENGTH(0), &ifi, sizeof ifi);
  return b;
}

bool has(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

}  // namespace

int main() {
  const auto od = read_eds(EDS_FILE);
  CHECK(od.size() > 400);
  // The EDS as Maxon publishes it: no TPDO event timer.
  CHECK(od.count({0x1800, 3}) == 1 && od.count({0x1800, 5}) == 0);

  tt::Config c = tt::Config::load(CONFIG_DIR "/oryx2.toml");
  CHECK(check_writes_against(od, c) > 4 * 30);
  tt::Config async = c;
  async.sync = false;
  CHECK(check_writes_against(od, async) > 4 * 30);
  // Without SYNC: TPDOs change-driven (type 255) with the inhibit time.
  bool type255 = false, inhibit = false;
  for (const auto& w : tt::configuration_writes(async, 1)) {
    type255 |= w.index == 0x1800 && w.sub == 2 && w.value == 255;
    inhibit |= w.index == 0x1800 && w.sub == 3 && w.value == 100;  // 10 ms in 100 us
    CHECK(!(w.index >= 0x1800 && w.index < 0x1A00 && w.sub == 5));
  }
  CHECK(type255 && inhibit);
  // Each PDO is invalidated before its mapping changes and valid after.
  const auto w1 = tt::configuration_writes(c, 3);
  const auto first_map =
      std::find_if(w1.begin(), w1.end(), [](const tt::SdoWrite& w) { return w.index == 0x1A00; });
  const auto disable = std::find_if(w1.begin(), w1.end(), [](const tt::SdoWrite& w) {
    return w.index == 0x1800 && w.sub == 1 && (w.value & 0x80000000u);
  });
  CHECK(disable < first_map);
  CHECK(std::any_of(w1.begin(), w1.end(), [](const tt::SdoWrite& w) {
    return w.index == 0x1800 && w.sub == 1 && w.value == 0x40000183u;
  }));

  // Units and limits.
  tt::DriveLimits d;
  CHECK(!tt::limits_problem(c, d));
  d.velocity_notation = -3;
  CHECK(has(tt::limits_problem(c, d).value_or(""), "0x608B = -3"));
  d = tt::DriveLimits{};
  d.max_acceleration = 15000;
  const std::string acc = tt::limits_problem(c, d).value_or("");
  CHECK(has(acc, "drive.quickstop_deceleration_rpm_s = 20000") && has(acc, "0x60C5 = 15000"));
  d = tt::DriveLimits{};
  d.max_motor_speed = 3000;
  const std::string spd = tt::limits_problem(c, d).value_or("");
  CHECK(has(spd, "drive.max_velocity_mps") && has(spd, "3581 motor rpm") &&
        has(spd, "0x6410:04 = 3000"));

  // Faults at start-up.
  using tt::FaultAction;
  CHECK(tt::classify_fault(false, 0x11, {0x8130}) == FaultAction::kNone);
  CHECK(tt::classify_fault(true, 0x11, {0x8130}) == FaultAction::kAutoReset);
  CHECK(tt::classify_fault(true, 0x11, {0x8130, 0x81FD, 0x00018120}) == FaultAction::kAutoReset);
  CHECK(tt::classify_fault(true, 0x13, {0x8130}) == FaultAction::kNeedsReset);
  CHECK(tt::classify_fault(true, 0x11, {0x8130, 0x2310}) == FaultAction::kNeedsReset);
  CHECK(tt::classify_fault(true, 0x11, {0x8150}) == FaultAction::kNeedsReset);
  CHECK(tt::classify_fault(true, 0x11, {}) == FaultAction::kNeedsReset);
  CHECK(tt::describe_errors({0x8130, 0x2310}) ==
        "0x8130 (CAN heartbeat error (life guard)), 0x2310 (over current)");

  // The interface, as rtnetlink describes it.
  const auto can0 = link_message(IFF_UP, "can", 1000000, CAN_STATE_ERROR_ACTIVE, 100);
  const auto l = tt::parse_link(can0.data(), can0.size());
  CHECK(l && l->up && l->kind == "can" && l->bitrate == 1000000 && l->state == 0 &&
        l->restart_ms == 100);
  CHECK(tt::judge_link("can0", *l, c).error.empty() &&
        tt::judge_link("can0", *l, c).warning.empty());
  const auto slow = link_message(IFF_UP, "can", 500000, 0, 100);
  const auto v_slow = tt::judge_link("can0", *tt::parse_link(slow.data(), slow.size()), c);
  CHECK(has(v_slow.error, "runs at 500000 bit/s but bus.bitrate is 1000000"));
  const auto down = link_message(0, "can", 1000000, CAN_STATE_STOPPED, 100);
  CHECK(has(tt::judge_link("can0", *tt::parse_link(down.data(), down.size()), c).error,
            "can0 is down: ip link set can0 type can bitrate 1000000 restart-ms 100"));
  const auto norestart = link_message(IFF_UP, "can", 1000000, 0, 0);
  CHECK(has(tt::judge_link("can0", *tt::parse_link(norestart.data(), norestart.size()), c).warning,
            "restart-ms 0"));
  const auto vcan = link_message(IFF_UP, "vcan", 0, 0, 0);
  const auto vv = tt::judge_link("vcan0", *tt::parse_link(vcan.data(), vcan.size()), c);
  CHECK(vv.error.empty() && has(vv.warning, "virtual CAN"));
  // Truncated or foreign messages are no link.
  CHECK(!tt::parse_link(can0.data(), 10));
  auto other = can0;
  other[4] = RTM_NEWADDR;
  CHECK(!tt::parse_link(other.data(), other.size()));
  auto cut = can0;
  cut.resize(cut.size() - 6);  // the last attribute runs past the end
  CHECK(!tt::parse_link(cut.data(), cut.size()));

  // The heartbeat: a refused send stays due; a sent one keeps the phase.
  tt::HeartbeatClock hb(0.040);
  CHECK(hb.due(0.0));
  CHECK(hb.due(0.001));  // the send at 0.0 was refused: still due
  hb.sent(0.001);
  CHECK(!hb.due(0.039) && hb.due(0.040));  // phase kept: 0.040, not 0.041
  hb.sent(0.041);
  CHECK(hb.next() > 0.0799 && hb.next() < 0.0801);
  hb.sent(0.300);  // held up past several deadlines: a period from now
  CHECK(hb.next() > 0.3399 && hb.next() < 0.3401);

  if (g_failures == 0) std::printf("test_startup: all checks passed\n");
  return g_failures;
}
