// truetrack-can-bridge --can IFACE --config FILE [--lcm-url URL]
//
// Wheel commands (ROVER_WHEEL_CMD) to four Maxon EPOS2 drives over CANopen
// on SocketCAN; measured wheel states and drive health back on LCM.
#include <signal.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>
#include <system_error>

#include "bridge.hpp"
#include "can_socket.hpp"
#include "config.hpp"
#include "lcm_node.hpp"

namespace {

void usage() {
  std::fprintf(stderr,
               "usage: truetrack-can-bridge --can IFACE --config FILE [--lcm-url URL]\n"
               "  --can IFACE      SocketCAN interface (can0, vcan0)\n"
               "  --config FILE    drive configuration (cpp-bridge/config/oryx2.toml)\n"
               "  --lcm-url URL    LCM URL (default: liblcm's, or $LCM_DEFAULT_URL)\n"
               "  --reset-faults   reset a drive found in Fault at start-up, whatever the\n"
               "                   fault (communication faults are reset without it)\n"
               "  --check-config   parse and validate the configuration, then exit\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::string iface, config_path, url;
  bool check_only = false;
  bool reset_faults = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](std::string* out) {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "truetrack-can-bridge: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      *out = argv[++i];
    };
    if (a == "--can")
      value(&iface);
    else if (a == "--config")
      value(&config_path);
    else if (a == "--lcm-url")
      value(&url);
    else if (a == "--check-config")
      check_only = true;
    else if (a == "--reset-faults")
      reset_faults = true;
    else if (a == "-h" || a == "--help") {
      usage();
      return 0;
    } else {
      std::fprintf(stderr, "truetrack-can-bridge: unknown argument %s\n", a.c_str());
      usage();
      return 2;
    }
  }
  if (config_path.empty() || (iface.empty() && !check_only)) {
    usage();
    return 2;
  }
  try {
    const tt::Config config = tt::Config::load(config_path);
    if (check_only) {
      std::printf("%s: ok\n", config_path.c_str());
      return 0;
    }
    // Signals arrive on a descriptor the loop polls, not in a handler.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    if (sigprocmask(SIG_BLOCK, &set, nullptr) != 0) throw std::runtime_error("sigprocmask");
    const int sfd = signalfd(-1, &set, SFD_CLOEXEC);
    if (sfd < 0) throw std::runtime_error("signalfd failed");

    tt::CanSocket can(iface);
    tt::LcmNode lcm(url);
    tt::Bridge bridge(config, can, lcm, tt::Channels{});
    try {
      bridge.check_interface();
    } catch (const tt::StartupError& e) {
      std::fprintf(stderr, "truetrack-can-bridge: %s\n", e.what());
      return 3;
    }
    try {
      bridge.start(reset_faults ? 0xF : 0);
    } catch (const tt::DriveFaultError& e) {
      // A fault that needs a person: stay up, hold the drives, say why on
      // ROVER_DRIVE_STATUS and wait for a fault_reset_t.
      std::fprintf(stderr, "truetrack-can-bridge: %s; holding the drives until then\n", e.what());
      bridge.hold_faulted(e.what());
    } catch (const tt::StartupError& e) {
      std::fprintf(stderr, "truetrack-can-bridge: start-up failed: %s\n", e.what());
      bridge.stop();
      return 3;
    }
    bridge.run(sfd);
    bridge.stop();
    bridge.report();
    ::close(sfd);
    return 0;
  } catch (const tt::ConfigError& e) {
    std::fprintf(stderr, "truetrack-can-bridge: %s\n", e.what());
    return 2;
  } catch (const std::system_error& e) {
    std::fprintf(stderr, "truetrack-can-bridge: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "truetrack-can-bridge: %s\n", e.what());
    return 1;
  }
}
