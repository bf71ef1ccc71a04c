// The generated C++ message code, built with the bridge's flags: doubles
// and the rest survive an encode/decode round trip, and a wrong fingerprint
// or a short buffer is refused. Without -fno-strict-aliasing, Debian LCM
// 1.3.1's headers decode doubles as 0.0 at -O2 (GCC 12): this test fails.
#include <cstring>
#include <vector>

#include "check.hpp"
#include "truetrack/drive_status_t.hpp"
#include "truetrack/wheel_cmd_t.hpp"

int main() {
  truetrack::wheel_cmd_t a{};
  a.utime = 123456789;
  a.source_utime = 42;
  const double v[4] = {0.13, -0.25, 1e-3, -7.5};
  std::memcpy(a.velocity, v, sizeof v);
  std::vector<uint8_t> buf(a.getEncodedSize());
  CHECK(a.encode(buf.data(), 0, static_cast<int>(buf.size())) == static_cast<int>(buf.size()));
  truetrack::wheel_cmd_t b{};
  CHECK(b.decode(buf.data(), 0, static_cast<int>(buf.size())) == static_cast<int>(buf.size()));
  for (int i = 0; i < 4; ++i) CHECK(b.velocity[i] == v[i]);
  CHECK(b.utime == a.utime && b.source_utime == 42);
  // Short buffer, wrong fingerprint.
  CHECK(b.decode(buf.data(), 0, static_cast<int>(buf.size()) - 1) < 0);
  buf[0] ^= 0xFF;
  CHECK(b.decode(buf.data(), 0, static_cast<int>(buf.size())) < 0);

  truetrack::drive_status_t s{};
  s.heartbeat_age[2] = 0.125f;
  s.fault = "node 3 (RL): EMCY 0x2310";
  std::vector<uint8_t> sb(s.getEncodedSize());
  s.encode(sb.data(), 0, static_cast<int>(sb.size()));
  truetrack::drive_status_t t{};
  CHECK(t.decode(sb.data(), 0, static_cast<int>(sb.size())) == static_cast<int>(sb.size()));
  CHECK(t.heartbeat_age[2] == 0.125f && t.fault == s.fault);
  if (g_failures == 0) std::printf("test_lcmtypes: all checks passed\n");
  return g_failures;
}
