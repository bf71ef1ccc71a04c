// Encode the contract values with lcm-gen's C++ headers (lcm-gen -x) and
// print "type hexbytes" per line; compared with Rust in lcmgen_compat.rs.
#include <cstdio>
#include <vector>

#include "truetrack/arm_estimate_t.hpp"
#include "truetrack/drive_cmd_t.hpp"
#include "truetrack/drive_status_t.hpp"
#include "truetrack/fault_reset_t.hpp"
#include "truetrack/ff_status_t.hpp"
#include "truetrack/gyro_t.hpp"
#include "truetrack/imu_t.hpp"
#include "truetrack/rocker_t.hpp"
#include "truetrack/wheel_cmd_t.hpp"
#include "truetrack/wheel_state_t.hpp"

template <typename T>
static void emit(const char* name, const T& m) {
  std::vector<unsigned char> b(m.getEncodedSize());
  if (m.encode(b.data(), 0, static_cast<int>(b.size())) != static_cast<int>(b.size())) return;
  std::printf("%s ", name);
  for (unsigned char c : b) std::printf("%02x", c);
  std::printf("\n");
}

int main() {
  truetrack::imu_t imu;
  imu.utime = 1700000000123456LL;
  imu.roll = 0.1;
  imu.pitch = -0.25;
  imu.yaw = 3.0;
  emit("truetrack.imu_t", imu);
  truetrack::wheel_cmd_t wc;
  wc.utime = 7;
  wc.source_utime = 6;
  const double v[4] = {0.13, 0.1838, -0.5, 1e-9};
  for (int i = 0; i < 4; i++) wc.velocity[i] = v[i];
  emit("truetrack.wheel_cmd_t", wc);
  truetrack::drive_status_t ds;
  ds.utime = 11;
  const int8_t node[4] = {1, 2, 3, 4}, state[4] = {5, 5, 8, 2}, er[4] = {0, 1, 2, -128};
  const int16_t emcy[4] = {0, 0, 0x3210, -32768};
  const float hb[4] = {0.01f, 0.02f, -1.0f, 1.5f};
  for (int i = 0; i < 4; i++) {
    ds.node_id[i] = node[i];
    ds.state[i] = state[i];
    ds.emcy_code[i] = emcy[i];
    ds.error_register[i] = er[i];
    ds.heartbeat_age[i] = hb[i];
  }
  ds.bus_state = 1;
  ds.tx_frames = 123456789;
  ds.rx_frames = 987654321;
  ds.error_frames = 3;
  ds.fault = "FR: overcurrent (0x2310)";
  emit("truetrack.drive_status_t", ds);
  truetrack::gyro_t gy;
  gy.utime = 19;
  gy.rate_x = 0.01;
  gy.rate_y = -0.125;
  gy.rate_z = 2.5;
  emit("truetrack.gyro_t", gy);
  truetrack::arm_estimate_t ae;
  ae.utime = 21;
  ae.side = 1;
  ae.relief_m = 0.08;
  ae.crossing_arm_m = 0.3197;
  ae.crossing_arm_se_m = 0.0003;
  ae.crossings = 2;
  ae.arm_m = 0.3201;
  ae.arm_se_m = 0.0002;
  ae.configured_arm_m = 0.33;
  ae.suggested = true;
  emit("truetrack.arm_estimate_t", ae);
  return 0;
}
