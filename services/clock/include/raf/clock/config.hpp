// The clock's configuration: the rules (config/rules.json, parsed by
// raf/rules.hpp as for every service) with the event's draw seed, and the
// service's endpoints (config/services.json, object "clock"). Parsed from
// JSON values; reading the files is the main's job.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "raf/json_file.hpp"
#include "raf/result.hpp"
#include "raf/rules.hpp"
#include "raf/teams.hpp"

namespace raf::clock {

// The robots' protocol is part of the rules (raf/rules.hpp).
using RobotProtocolConfig = raf::RobotProtocolRules;

// What the clock runs with: the rules, and how this event draws the parts.
struct ClockConfig {
  Rules rules;
  std::uint64_t draw_seed = 0;
  // Rehearsals and the demo: every run gets these types (e.g. "BGGR", slot 1
  // first) instead of a random draw. Empty: the random draw of the rules.
  std::string fixed_draw;
  // A fixed seed (draw_seed for every trial) is for rehearsals: the draws
  // can be known in advance, and every display says so. Otherwise each
  // start_trial brings a seed from the OS's random source.
  bool fixed_seed = true;
  // The event's teams (config/teams.json): a trial's team must be listed.
  Teams teams = {};
};

enum class BroadcastMode { Broadcast, Multicast, Unicast };

struct UdpTarget {
  std::string address;
  std::uint16_t port = 0;
};

struct BroadcastConfig {
  BroadcastMode mode = BroadcastMode::Broadcast;
  std::string address = "255.255.255.255";
  std::uint16_t port = 44833;
  std::vector<UdpTarget> targets;  // unicast mode
  double rate_hz = 10;
  // Where the datagrams go: address:port, or every target in unicast mode.
  std::vector<UdpTarget> destinations() const;
};

struct ServiceConfig {
  std::string referee_connect = "tcp://127.0.0.1:5552";
  std::string pub_bind = "tcp://*:5561";
  std::string cmd_bind = "tcp://*:5562";
  std::string journal = "var/clock.sqlite";
  std::string robot_udp_bind = "0.0.0.0";
  BroadcastConfig broadcast;
  // Set: a fixed seed, for rehearsals only. Absent: a seed from the OS's
  // random source at every trial.
  std::optional<std::uint64_t> draw_seed;
  // Optional CurveZMQ on the command socket: server key pair file and
  // allow-list file (empty: no authentication).
  std::string curve_server_keys;
  std::string curve_allowed_clients;
};

// services.json: the "clock" object.
Result<ServiceConfig> parse_services(const Json& services,
                                     const std::string& where = "services.json");

const char* to_string(BroadcastMode mode);

}  // namespace raf::clock
