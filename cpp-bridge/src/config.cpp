#include "config.hpp"

#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <vector>

namespace tt {
namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

/// Strip a comment that is not inside a string.
std::string strip_comment(const std::string& s) {
  bool in_str = false;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '"') in_str = !in_str;
    if (s[i] == '#' && !in_str) return s.substr(0, i);
  }
  return s;
}

double number(const std::string& v, const std::string& where) {
  if (v == "true" || v == "false") {
    return v == "true" ? 1.0 : 0.0;
  }
  try {
    size_t used = 0;
    double d;
    if (v.rfind("0x", 0) == 0 || v.rfind("0X", 0) == 0) {
      d = static_cast<double>(std::stoull(v.substr(2), &used, 16));
      used += 2;
    } else {
      d = std::stod(v, &used);
    }
    if (used != v.size() || !std::isfinite(d)) throw std::invalid_argument(v);
    return d;
  } catch (const std::exception&) {
    throw ConfigError(where + " = " + v + " is not a number");
  }
}

}  // namespace

Config Config::load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read the configuration file " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  return parse(ss.str(), path);
}

Config Config::parse(const std::string& text, const std::string& origin) {
  Config c;
  using Setter = std::function<void(const std::string&, const std::string&)>;
  auto integer = [](auto* field) {
    return [field](const std::string& v, const std::string& where) {
      const double d = number(v, where);
      if (d != std::floor(d)) throw ConfigError(where + ": expected an integer, got " + v);
      *field = static_cast<std::remove_pointer_t<decltype(field)>>(d);
    };
  };
  auto real = [](double* field) {
    return [field](const std::string& v, const std::string& where) { *field = number(v, where); };
  };
  auto boolean = [](bool* field) {
    return [field](const std::string& v, const std::string& where) {
      if (v != "true" && v != "false") throw ConfigError(where + ": expected true or false");
      *field = v == "true";
    };
  };
  auto on_exit = [](OnExit* field) {
    return [field](const std::string& v, const std::string& where) {
      if (v == "\"disable\"")
        *field = OnExit::kDisable;
      else if (v == "\"quick-stop\"")
        *field = OnExit::kQuickStop;
      else
        throw ConfigError(where + ": expected \"disable\" or \"quick-stop\", got " + v);
    };
  };
  auto array4 = [](auto* field) {
    return [field](const std::string& v, const std::string& where) {
      if (v.size() < 2 || v.front() != '[' || v.back() != ']')
        throw ConfigError(where + ": expected an array of 4 numbers, [a, b, c, d]");
      std::vector<std::string> items;
      std::stringstream ss(v.substr(1, v.size() - 2));
      std::string item;
      while (std::getline(ss, item, ',')) items.push_back(trim(item));
      if (items.size() != kWheels)
        throw ConfigError(where + ": expected 4 values (FL, FR, RL, RR), got " +
                          std::to_string(items.size()));
      for (int i = 0; i < kWheels; ++i) {
        const double d = number(items[i], where);
        if (d != std::floor(d)) throw ConfigError(where + ": expected integers");
        (*field)[i] = static_cast<typename std::remove_pointer_t<decltype(field)>::value_type>(d);
      }
    };
  };
  int master = c.master_node_id;
  const std::map<std::string, Setter> keys = {
      {"bus.master_node_id", integer(&master)},
      {"bus.bitrate", integer(&c.bitrate)},
      {"bus.heartbeat_ms", integer(&c.heartbeat_ms)},
      {"bus.consumer_heartbeat_ms", integer(&c.consumer_heartbeat_ms)},
      {"bus.drive_heartbeat_ms", integer(&c.drive_heartbeat_ms)},
      {"bus.sync", boolean(&c.sync)},
      {"bus.cycle_ms", integer(&c.cycle_ms)},
      {"bus.tpdo_inhibit_ms", real(&c.tpdo_inhibit_ms)},
      {"bus.status_hz", real(&c.status_hz)},
      {"timeouts.command_s", real(&c.command_s)},
      {"timeouts.drive_lost_ms", integer(&c.drive_lost_ms)},
      {"timeouts.sdo_ms", integer(&c.sdo_ms)},
      {"timeouts.sdo_retries", integer(&c.sdo_retries)},
      {"timeouts.bootup_ms", integer(&c.bootup_ms)},
      {"timeouts.state_ms", integer(&c.state_ms)},
      {"timeouts.reinit_backoff_min_s", real(&c.reinit_backoff_min_s)},
      {"timeouts.reinit_backoff_max_s", real(&c.reinit_backoff_max_s)},
      {"timeouts.stop_s", real(&c.stop_s)},
      {"drive.gear_ratio", real(&c.gear_ratio)},
      {"drive.wheel_radius_m", real(&c.wheel_radius_m)},
      {"drive.encoder_counts", integer(&c.encoder_counts)},
      {"drive.max_velocity_mps", real(&c.max_velocity_mps)},
      {"drive.profile_acceleration_rpm_s", integer(&c.profile_acceleration_rpm_s)},
      {"drive.profile_deceleration_rpm_s", integer(&c.profile_deceleration_rpm_s)},
      {"drive.quickstop_deceleration_rpm_s", integer(&c.quickstop_deceleration_rpm_s)},
      {"drive.vendor_id", integer(&c.vendor_id)},
      {"drive.on_exit", on_exit(&c.on_exit)},
      {"wheels.node_id", array4(&c.node_id)},
      {"wheels.direction", array4(&c.direction)},
  };
  std::stringstream in(text);
  std::string line, section;
  int n = 0;
  std::map<std::string, int> seen;
  while (std::getline(in, line)) {
    ++n;
    const std::string where = origin + ":" + std::to_string(n);
    line = trim(strip_comment(line));
    if (line.empty()) continue;
    if (line.front() == '[') {
      if (line.back() != ']') throw ConfigError(where + ": unterminated section header");
      section = trim(line.substr(1, line.size() - 2));
      continue;
    }
    const auto eq = line.find('=');
    if (eq == std::string::npos) throw ConfigError(where + ": expected key = value");
    const std::string key = (section.empty() ? "" : section + ".") + trim(line.substr(0, eq));
    const std::string value = trim(line.substr(eq + 1));
    const auto k = keys.find(key);
    if (k == keys.end()) throw ConfigError(where + ": unknown key " + key);
    if (seen.count(key))
      throw ConfigError(where + ": " + key + " repeats line " + std::to_string(seen[key]));
    seen[key] = n;
    try {
      k->second(value, where + ": " + key);
    } catch (const std::out_of_range&) {
      throw ConfigError(where + ": " + key + " is out of range");
    }
  }
  if (master < 1 || master > 127) throw ConfigError(origin + ": bus.master_node_id must be 1..127");
  c.master_node_id = static_cast<uint8_t>(master);
  c.validate();
  return c;
}

void Config::validate() const {
  auto need = [](bool ok, const std::string& what) {
    if (!ok) throw ConfigError("configuration: " + what);
  };
  need(bitrate >= 10000 && bitrate <= 1000000, "bus.bitrate must be 10k..1M bit/s");
  need(heartbeat_ms >= 10 && heartbeat_ms <= 10000, "bus.heartbeat_ms must be 10..10000");
  need(consumer_heartbeat_ms >= heartbeat_ms + 10 && consumer_heartbeat_ms <= 1000,
       "bus.consumer_heartbeat_ms must be at least bus.heartbeat_ms + 10 ms (the bridge's "
       "scheduling jitter) and at most 1000 ms, so the drives stop within a second of the "
       "bridge dying");
  need(drive_heartbeat_ms >= 10 && drive_heartbeat_ms < drive_lost_ms,
       "bus.drive_heartbeat_ms must be 10 ms or more and below timeouts.drive_lost_ms");
  need(cycle_ms >= 1 && cycle_ms <= 1000, "bus.cycle_ms must be 1..1000");
  need(tpdo_inhibit_ms >= 0.1 && tpdo_inhibit_ms <= cycle_ms,
       "bus.tpdo_inhibit_ms must be 0.1 ms or more and at most bus.cycle_ms");
  need(status_hz > 0 && status_hz <= 1000, "bus.status_hz must be in (0, 1000]");
  need(command_s > 0 && command_s <= 10, "timeouts.command_s must be in (0, 10] s");
  need(sdo_ms >= 1 && sdo_retries >= 0 && sdo_retries <= 10,
       "timeouts.sdo_ms >= 1 and timeouts.sdo_retries 0..10");
  need(bootup_ms >= 1 && state_ms >= 1, "timeouts.bootup_ms and timeouts.state_ms must be >= 1");
  need(reinit_backoff_min_s > 0 && reinit_backoff_max_s >= reinit_backoff_min_s,
       "timeouts.reinit_backoff_min_s > 0 and <= timeouts.reinit_backoff_max_s");
  need(stop_s >= 0 && stop_s <= 10, "timeouts.stop_s must be 0..10 s");
  need(gear_ratio > 0 && gear_ratio < 10000, "drive.gear_ratio must be in (0, 10000)");
  need(wheel_radius_m > 0.01 && wheel_radius_m < 2, "drive.wheel_radius_m must be in (0.01, 2) m");
  need(encoder_counts > 0, "drive.encoder_counts must be positive");
  need(max_velocity_mps > 0 && max_velocity_mps < 10, "drive.max_velocity_mps must be in (0, 10)");
  need(profile_acceleration_rpm_s > 0 && profile_deceleration_rpm_s > 0 &&
           quickstop_deceleration_rpm_s > 0,
       "drive.*_rpm_s must be positive");
  for (int i = 0; i < kWheels; ++i) {
    need(node_id[i] >= 1 && node_id[i] <= 127, "wheels.node_id must be 1..127");
    need(node_id[i] != master_node_id, "wheels.node_id must differ from bus.master_node_id");
    for (int j = 0; j < i; ++j) need(node_id[i] != node_id[j], "wheels.node_id must be distinct");
    need(direction[i] == 1 || direction[i] == -1, "wheels.direction must be 1 or -1");
  }
}

}  // namespace tt
