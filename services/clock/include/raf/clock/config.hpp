// The clock's configuration: the rules' timing, draw and robot protocol
// (config/rules.json) and the service's endpoints (config/services.json,
// object "clock"). Parsed from JSON values; reading the files is the main's job.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "raf/json_file.hpp"
#include "raf/result.hpp"

namespace raf::clock {

// Which part types a round's draw may give, and which must appear at least once.
struct DrawRule {
  std::vector<char> allowed;   // e.g. {'B', 'G'}
  std::vector<char> required;  // e.g. {'G'}
};

struct RobotProtocolConfig {
  std::uint16_t port = 44832;
  std::string before_run_answer = "STOP";
  std::string unknown_answer = "ERR";
  char empty_slot = 'X';
  std::size_t max_request_bytes = 64;
};

struct ClockConfig {
  double trial_duration_s = 600;
  std::map<int, double> run_start_spacing_s;           // round -> seconds between run starts
  std::map<int, DrawRule> draw;                        // round -> rule
  std::vector<int> incoming_part_ids{40, 41, 42, 43};  // part id of slot 1..4
  std::uint64_t draw_seed = 0;
  // Rehearsals and the demo: every run gets these types (e.g. "BGGR", slot 1
  // first) instead of a random draw. Empty: the random draw of the rules.
  std::string fixed_draw;
  RobotProtocolConfig robot;

  double spacing_s(int round) const;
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
  std::uint64_t draw_seed = 0;
  // Optional CurveZMQ on the command socket: server key pair file and
  // allow-list file (empty: no authentication).
  std::string curve_server_keys;
  std::string curve_allowed_clients;
};

// rules.json: "trial_duration_s", "run_start_spacing_s", "draw",
// "robot_protocol", optional "incoming_part_ids". Errors name the key.
Result<ClockConfig> parse_rules(const Json& rules, const std::string& where = "rules.json");
// services.json: the "clock" object.
Result<ServiceConfig> parse_services(const Json& services,
                                     const std::string& where = "services.json");

const char* to_string(BroadcastMode mode);

}  // namespace raf::clock
