// bus-report [CONFIG]: the CAN bus load of one control cycle of the bridge
// at the configured bit rate, and the highest control rate four drives
// allow, from the frames the bridge actually sends and receives.
#include <cstdio>
#include <exception>

#include "canopen.hpp"
#include "config.hpp"

int main(int argc, char** argv) {
  using tt::canopen::frame_bits;
  try {
    const tt::Config c = argc > 1 ? tt::Config::load(argv[1]) : tt::Config{};
    struct Row {
      const char* what;
      int count;
      int len;
    };
    // One cycle: 4 RPDO1 (controlword + target velocity, 6 bytes), SYNC
    // (0 bytes), 4 TPDO1 (statusword, velocity, current, 8 bytes), 4 TPDO2
    // (position, 4 bytes).
    const Row cycle[] = {
        {"RPDO1 controlword+target velocity", tt::kWheels, 6},
        {"SYNC", c.sync ? 1 : 0, 0},
        {"TPDO1 statusword+velocity+current", tt::kWheels, 8},
        {"TPDO2 position", tt::kWheels, 4},
    };
    int nominal = 0, worst = 0;
    std::printf("one control cycle at %d bit/s:\n", c.bitrate);
    for (const Row& r : cycle) {
      const auto b = frame_bits(r.len);
      std::printf("  %d x %-36s %3d..%3d bits each\n", r.count, r.what, b.nominal, b.worst);
      nominal += r.count * b.nominal;
      worst += r.count * b.worst;
    }
    const double us_nom = 1e6 * nominal / c.bitrate, us_worst = 1e6 * worst / c.bitrate;
    std::printf("  total %d bits nominal, %d worst-case stuffed: %.1f..%.1f us on the bus\n",
                nominal, worst, us_nom, us_worst);
    // Background load per second: heartbeats of the bridge and the drives.
    const double hb = frame_bits(1).worst *
                      (1000.0 / c.heartbeat_ms + tt::kWheels * 1000.0 / c.drive_heartbeat_ms);
    const double per_s = c.bitrate - hb;
    for (double hz : {20.0, 50.0, 100.0, 200.0, 500.0, 1000.0})
      std::printf("  at %6.0f Hz: %5.1f %% bus load (worst case, heartbeats included)\n", hz,
                  100.0 * (hz * worst + hb) / c.bitrate);
    std::printf("  highest control rate: %.0f Hz at 100 %% load, %.0f Hz at a 50 %% design limit\n",
                per_s / worst, (0.5 * c.bitrate - hb) / worst);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bus-report: %s\n", e.what());
    return 2;
  }
}
