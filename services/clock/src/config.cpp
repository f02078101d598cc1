#include "raf/clock/config.hpp"

#include <algorithm>
#include <limits>
#include <sstream>

#include "raf/parse.hpp"

namespace raf::clock {

namespace {

char parse_type_letter(const JsonReader& r) {
  std::string t = r.as_string();
  if (t != "R" && t != "G" && t != "B") r.fail("expected \"R\", \"G\" or \"B\"");
  return t[0];
}

std::vector<char> parse_letters(const JsonReader& r) {
  std::vector<char> out;
  for (std::size_t i = 0; i < r.size(); ++i) out.push_back(parse_type_letter(r.at(i)));
  return out;
}

// Rounds are numbered from 1; the rules have three, a league may have more.
constexpr int kMaxRound = 1000;

int parse_round_key(const JsonReader& parent, const std::string& key) {
  if (const auto round = parse_int(key, 1, kMaxRound)) return *round;
  parent.at(key).fail("the key must be a round number (1.." + std::to_string(kMaxRound) + ")");
}

std::string shortest(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

// A number within [lo, hi] (JSON has no NaN; 1e308 is a number too).
double bounded_number(const JsonReader& r, const std::string& key, double lo, double hi) {
  const double v = r.number(key);
  if (!(v >= lo && v <= hi))
    r.at(key).fail("must be " + shortest(lo) + ".." + shortest(hi) + ", got " + shortest(v));
  return v;
}

std::map<int, DrawRule> parse_draw(const JsonReader& r, std::size_t slots) {
  std::map<int, DrawRule> out;
  if (!r.json().is_object() || r.json().empty())
    r.fail("needs the draw rule of each round, e.g. {\"1\": {\"allowed\": [\"B\"], ...}}");
  for (const auto& [key, value] : r.json().items()) {
    int round = parse_round_key(r, key);
    JsonReader rule = r.at(key);
    DrawRule d;
    d.allowed = parse_letters(rule.at("allowed"));
    d.required = parse_letters(rule.at("required"));
    if (d.allowed.empty()) rule.at("allowed").fail("needs at least one type");
    for (char t : d.required)
      if (std::find(d.allowed.begin(), d.allowed.end(), t) == d.allowed.end())
        rule.at("required").fail(std::string("type ") + t + " is required but not allowed");
    if (d.required.size() > slots) rule.at("required").fail("more required types than slots");
    out[round] = d;
  }
  return out;
}

std::map<int, double> parse_spacing(const JsonReader& r) {
  std::map<int, double> out;
  for (const auto& [key, value] : r.json().items()) {
    double s = bounded_number(r, key, 0, 3600);
    out[parse_round_key(r, key)] = s;
  }
  return out;
}

std::uint16_t parse_port(const JsonReader& r, const std::string& key) {
  int p = r.integer(key);
  if (p < 0 || p > 65535) r.at(key).fail("not a UDP port");
  return static_cast<std::uint16_t>(p);
}

RobotProtocolConfig parse_robot(const JsonReader& r) {
  RobotProtocolConfig c;
  c.port = parse_port(r, "port");
  c.before_run_answer = r.string_or("before_run_answer", c.before_run_answer);
  c.unknown_answer = r.string_or("unknown_answer", c.unknown_answer);
  std::string empty = r.string_or("empty_slot", "X");
  if (empty.size() != 1) r.at("empty_slot").fail("expected one character");
  c.empty_slot = empty[0];
  int max = r.integer_or("max_request_bytes", static_cast<int>(c.max_request_bytes));
  if (max < 4 || max > 2048) r.at("max_request_bytes").fail("must be 4..2048");
  c.max_request_bytes = static_cast<std::size_t>(max);
  return c;
}

BroadcastMode parse_mode(const JsonReader& r) {
  std::string m = r.as_string();
  if (m == "broadcast") return BroadcastMode::Broadcast;
  if (m == "multicast") return BroadcastMode::Multicast;
  if (m == "unicast") return BroadcastMode::Unicast;
  r.fail("expected \"broadcast\", \"multicast\" or \"unicast\"");
}

BroadcastConfig parse_broadcast(const JsonReader& r) {
  BroadcastConfig b;
  if (r.has("mode")) b.mode = parse_mode(r.at("mode"));
  b.address = r.string_or("address", b.address);
  if (r.has("port")) b.port = parse_port(r, "port");
  // >= 10 Hz for the displays; <= 100 Hz so that a typo cannot flood the network.
  if (r.has("rate_hz")) b.rate_hz = bounded_number(r, "rate_hz", 10, 100);
  if (r.has("targets")) {
    JsonReader t = r.at("targets");
    for (std::size_t i = 0; i < t.size(); ++i) {
      JsonReader one = t.at(i);
      b.targets.push_back({one.string("address"), parse_port(one, "port")});
    }
  }
  if (b.mode == BroadcastMode::Unicast && b.targets.empty())
    r.at("targets").fail("unicast mode needs at least one target");
  return b;
}

}  // namespace

double ClockConfig::spacing_s(int round) const {
  auto it = run_start_spacing_s.find(round);
  return it == run_start_spacing_s.end() ? 0.0 : it->second;
}

std::vector<UdpTarget> BroadcastConfig::destinations() const {
  if (mode == BroadcastMode::Unicast) return targets;
  return {{address, port}};
}

const char* to_string(BroadcastMode mode) {
  switch (mode) {
    case BroadcastMode::Broadcast:
      return "broadcast";
    case BroadcastMode::Multicast:
      return "multicast";
    case BroadcastMode::Unicast:
      return "unicast";
  }
  return "?";
}

Result<ClockConfig> parse_rules(const Json& rules, const std::string& where) {
  try {
    JsonReader r(rules, "");
    ClockConfig c;
    c.trial_duration_s = bounded_number(r, "trial_duration_s", 1, 86400);
    if (r.has("incoming_part_ids")) {
      JsonReader ids = r.at("incoming_part_ids");
      c.incoming_part_ids.clear();
      for (std::size_t i = 0; i < ids.size(); ++i) {
        auto id = json_integer_in(ids.at(i).json(), 0, std::numeric_limits<int>::max());
        if (!id) ids.at(i).fail("expected a part id, an integer 0..2147483647");
        c.incoming_part_ids.push_back(static_cast<int>(*id));
      }
      if (c.incoming_part_ids.empty()) ids.fail("needs at least one part id");
    }
    c.run_start_spacing_s = parse_spacing(r.at("run_start_spacing_s"));
    c.draw = parse_draw(r.at("draw"), c.incoming_part_ids.size());
    c.robot = parse_robot(r.at("robot_protocol"));
    return c;
  } catch (const KeyError& e) {
    return make_error(where + ": " + (e.key.empty() ? "(top level)" : e.key) + ": " + e.reason);
  } catch (const Json::exception& e) {
    return make_error(where + ": " + e.what());
  }
}

Result<ServiceConfig> parse_services(const Json& services, const std::string& where) {
  try {
    JsonReader root(services, "");
    JsonReader r = root.at("clock");
    ServiceConfig c;
    c.referee_connect = r.string_or("referee_connect", c.referee_connect);
    c.pub_bind = r.string_or("pub_bind", c.pub_bind);
    c.cmd_bind = r.string_or("cmd_bind", c.cmd_bind);
    c.journal = r.string_or("journal", c.journal);
    c.robot_udp_bind = r.string_or("robot_udp_bind", c.robot_udp_bind);
    if (r.has("broadcast")) c.broadcast = parse_broadcast(r.at("broadcast"));
    if (r.has("draw_seed")) {
      auto seed =
          json_integer_in(r.at("draw_seed").json(), 0, std::numeric_limits<std::int64_t>::max());
      if (!seed) r.at("draw_seed").fail("expected an integer >= 0");
      c.draw_seed = static_cast<std::uint64_t>(*seed);
    }
    c.curve_server_keys = r.string_or("curve_server_keys", "");
    c.curve_allowed_clients = r.string_or("curve_allowed_clients", "");
    return c;
  } catch (const KeyError& e) {
    return make_error(where + ": " + (e.key.empty() ? "(top level)" : e.key) + ": " + e.reason);
  } catch (const Json::exception& e) {
    return make_error(where + ": " + e.what());
  }
}

}  // namespace raf::clock
