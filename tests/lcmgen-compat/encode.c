/* Encode fixed values with lcm-gen's C output; print
 * "type fingerprint hexbytes" per line. Values must match encode.py and
 * rust/truetrack-msgs/tests/lcmgen_compat.rs. */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>

#include "truetrack_imu_t.h"
#include "truetrack_rocker_t.h"
#include "truetrack_drive_cmd_t.h"
#include "truetrack_wheel_cmd_t.h"
#include "truetrack_wheel_state_t.h"
#include "truetrack_drive_status_t.h"
#include "truetrack_ff_status_t.h"
#include "truetrack_arm_estimate_t.h"
#include "truetrack_fault_reset_t.h"
#include "truetrack_gyro_t.h"
#include "tttest_outer_t.h"

#define EMIT(T, NAME, v)                                              \
  do {                                                                \
    int n = T##_encoded_size(&v);                                     \
    uint8_t *b = malloc(n);                                           \
    if (T##_encode(b, 0, n, &v) != n) return 1;                       \
    printf("%s %016" PRIx64 " ", NAME, (uint64_t)__##T##_get_hash()); \
    for (int i = 0; i < n; i++) printf("%02x", b[i]);                 \
    printf("\n");                                                     \
    free(b);                                                          \
  } while (0)

int main(void) {
  truetrack_imu_t imu = {.utime = 1700000000123456LL, .roll = 0.1, .pitch = -0.25, .yaw = 3.0};
  EMIT(truetrack_imu_t, "truetrack.imu_t", imu);
  truetrack_rocker_t rk = {.utime = -5, .angle = 0.0625};
  EMIT(truetrack_rocker_t, "truetrack.rocker_t", rk);
  truetrack_drive_cmd_t dc = {.utime = 42, .forward_velocity = 0.13, .yaw_rate = -0.05};
  EMIT(truetrack_drive_cmd_t, "truetrack.drive_cmd_t", dc);
  truetrack_wheel_cmd_t wc = {.utime = 7, .source_utime = 6, .velocity = {0.13, 0.1838, -0.5, 1e-9}};
  EMIT(truetrack_wheel_cmd_t, "truetrack.wheel_cmd_t", wc);
  truetrack_wheel_state_t ws = {.utime = 9,
                                .velocity = {1, 2, 3, 4},
                                .current = {0.5, -0.5, 1.25, 0},
                                .position = {-100000, 0, 7, 2147483647},
                                .statusword = {0x0637, 0x0027, -1, 8}};
  EMIT(truetrack_wheel_state_t, "truetrack.wheel_state_t", ws);
  truetrack_drive_status_t ds = {.utime = 11,
                                 .node_id = {1, 2, 3, 4},
                                 .state = {5, 5, 8, 2},
                                 .emcy_code = {0, 0, 0x3210, -32768},
                                 .error_register = {0, 1, 2, -128},
                                 .heartbeat_age = {0.01f, 0.02f, -1.0f, 1.5f},
                                 .bus_state = 1,
                                 .tx_frames = 123456789,
                                 .rx_frames = 987654321,
                                 .error_frames = 3,
                                 .fault = "FR: overcurrent (0x2310)"};
  EMIT(truetrack_drive_status_t, "truetrack.drive_status_t", ds);
  truetrack_ff_status_t ff = {.utime = 13,
                              .kinematic_height = {-0.05, -0.04, -0.05, -0.06},
                              .pseudo_height = {0, 0.01, 0, -0.01},
                              .vertical_velocity = {0, 0.13, 0, 0},
                              .wheel_velocity = {0.13, 0.1838, 0.13, 0.13},
                              .reference_wheel = 2,
                              .estimator = 3,
                              .flags = 0x88,
                              .compute_time_us = 0.25f,
                              .rejected_inputs = 17,
                              .angle_noise_deg = 0.3f,
                              .rate_noise_dps = 0.05f,
                              .window_s = 0.35f,
                              .odometry_m = {12.5, -0.25}};
  EMIT(truetrack_ff_status_t, "truetrack.ff_status_t", ff);
  truetrack_gyro_t gy = {.utime = 19, .rate_x = 0.01, .rate_y = -0.125, .rate_z = 2.5};
  EMIT(truetrack_gyro_t, "truetrack.gyro_t", gy);
  truetrack_fault_reset_t fr = {.utime = 15, .wheel_mask = 15};
  EMIT(truetrack_fault_reset_t, "truetrack.fault_reset_t", fr);
  truetrack_arm_estimate_t ae = {.utime = 21,
                                 .side = 1,
                                 .relief_m = 0.08,
                                 .crossing_arm_m = 0.3197,
                                 .crossing_arm_se_m = 0.0003,
                                 .crossings = 2,
                                 .arm_m = 0.3201,
                                 .arm_se_m = 0.0002,
                                 .configured_arm_m = 0.33,
                                 .suggested = 1};
  EMIT(truetrack_arm_estimate_t, "truetrack.arm_estimate_t", ae);

  tttest_inner_t items[2] = {{.a = -2, .name = "first", .v = {1.5, -2.5}},
                             {.a = 300, .name = "", .v = {0, 1e300}}};
  int8_t g0[2] = {1, -1}, g1[2] = {2, -2}, g2[2] = {3, -3};
  int8_t *grid[3] = {g0, g1, g2};
  uint8_t raw[2] = {0xde, 0xad};
  tttest_outer_t o = {.utime = 99,
                      .n = 2,
                      .items = items,
                      .m = 2,
                      .grid = grid,
                      .flags = {1, 0},
                      .raw = raw,
                      .tags = {"alpha", "beta"},
                      .f = -0.75f,
                      .single = {.a = 5, .name = "one", .v = {0.25, 0.5}}};
  for (int i = 0; i < 40; i++) o.big[i] = (int16_t)(i * 1000 - 20000);
  EMIT(tttest_outer_t, "tttest.outer_t", o);
  return 0;
}
