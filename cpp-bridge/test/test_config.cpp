// The configuration parser: the shipped file loads, and every kind of bad
// input is an error that names the key or line.
#include <string>

#include "check.hpp"
#include "config.hpp"

static std::string error_of(const std::string& text) {
  try {
    tt::Config::parse(text, "t.toml");
  } catch (const tt::ConfigError& e) {
    return e.what();
  }
  return "";
}

static bool has(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

int main() {
  const tt::Config c = tt::Config::load(CONFIG_DIR "/oryx2.toml");
  CHECK(c.node_id[3] == 4 && c.direction[1] == -1 && c.master_node_id == 127);
  CHECK(c.vendor_id == 0xFB && c.sync && c.consumer_heartbeat_ms == 150);

  CHECK(has(error_of("[bus]\nheartbeat = 1\n"), "t.toml:2: unknown key bus.heartbeat"));
  CHECK(has(error_of("[drive]\ngear_ratio = fast\n"), "drive.gear_ratio = fast is not a number"));
  CHECK(has(error_of("[wheels]\nnode_id = [1, 2, 3]\n"), "expected 4 values"));
  CHECK(has(error_of("[wheels]\nnode_id = [1, 2, 3, 3]\n"), "distinct"));
  CHECK(has(error_of("[wheels]\ndirection = [1, 1, 0, 1]\n"), "wheels.direction"));
  CHECK(has(error_of("[bus]\nconsumer_heartbeat_ms = 45\n"), "bus.heartbeat_ms + 10 ms"));
  CHECK(has(error_of("[bus]\nconsumer_heartbeat_ms = 1500\n"), "at most 1000 ms"));
  // A heartbeat well under the consumer time: 50 ms against 150 ms.
  CHECK(error_of("[bus]\nheartbeat_ms = 50\nconsumer_heartbeat_ms = 150\n").empty());
  CHECK(has(error_of("[drive]\non_exit = \"coast\"\n"), "\"disable\" or \"quick-stop\""));
  CHECK(tt::Config::parse("[drive]\non_exit = \"quick-stop\"\n", "t").on_exit ==
        tt::Config::OnExit::kQuickStop);
  CHECK(c.on_exit == tt::Config::OnExit::kDisable && c.heartbeat_ms == 40);
  CHECK(has(error_of("[bus]\ntpdo_inhibit_ms = 50\n"), "bus.tpdo_inhibit_ms"));
  CHECK(has(error_of("[bus]\nsync = yes\n"), "true or false"));
  CHECK(has(error_of("[bus]\nbitrate = 1\nbitrate = 2\n"), "repeats line 2"));
  CHECK(has(error_of("[bus\n"), "unterminated"));
  CHECK(has(error_of("[drive]\nwheel_radius_m = -1\n"), "drive.wheel_radius_m"));
  CHECK(has(error_of("[bus]\nmaster_node_id = 1\n"), "differ from bus.master_node_id"));
  CHECK(error_of("# only a comment\n[bus]\ncycle_ms = 10 # ok\n").empty());
  bool threw = false;
  try {
    tt::Config::load("/nonexistent/bridge.toml");
  } catch (const tt::ConfigError& e) {
    threw = has(e.what(), "cannot read");
  }
  CHECK(threw);
  if (g_failures == 0) std::printf("test_config: all checks passed\n");
  return g_failures;
}
