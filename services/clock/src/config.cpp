#include "raf/clock/config.hpp"

#include <algorithm>
#include <limits>

#include "raf/json_range.hpp"
#include "raf/parse.hpp"

namespace raf::clock {

namespace {

std::uint16_t parse_port(const JsonReader& r, const std::string& key) {
  int p = r.integer(key);
  if (p < 0 || p > 65535) r.at(key).fail("not a UDP port");
  return static_cast<std::uint16_t>(p);
}

BroadcastMode parse_mode(const JsonReader& r) {
  std::string m = r.as_string();
  if (m == "broadcast") return BroadcastMode::Broadcast;
  if (m == "multicast") return BroadcastMode::Multicast;
  if (m == "unicast") return BroadcastMode::Unicast;
  r.fail("expected \"broadcast\", \"multicast\" or \"unicast\"");
}

BroadcastConfig parse_broadcast(const JsonReader& r) {
  r.only_keys({"mode", "address", "port", "targets", "rate_hz"});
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
      one.only_keys({"address", "port"});
      b.targets.push_back({one.string("address"), parse_port(one, "port")});
    }
  }
  if (b.mode == BroadcastMode::Unicast && b.targets.empty())
    r.at("targets").fail("unicast mode needs at least one target");
  return b;
}

}  // namespace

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

Result<ServiceConfig> parse_services(const Json& services, const std::string& where) {
  return parse_json<ServiceConfig>(services, where, [](const JsonReader& root) {
    JsonReader r = root.at("clock");
    ServiceConfig c;
    c.referee_connect = r.string_or("referee_connect", c.referee_connect);
    c.pub_bind = r.string_or("pub_bind", c.pub_bind);
    c.cmd_bind = r.string_or("cmd_bind", c.cmd_bind);
    c.journal = r.string_or("journal", c.journal);
    c.robot_udp_bind = r.string_or("robot_udp_bind", c.robot_udp_bind);
    if (r.has("broadcast")) c.broadcast = parse_broadcast(r.at("broadcast"));
    r.only_keys({"referee_connect", "pub_bind", "cmd_bind", "journal", "robot_udp_bind",
                 "broadcast", "draw_seed", "curve_server_keys", "curve_allowed_clients"});
    if (r.has("draw_seed")) {
      auto seed =
          json_integer_in(r.at("draw_seed").json(), 0, std::numeric_limits<std::int64_t>::max());
      if (!seed) r.at("draw_seed").fail("expected an integer >= 0");
      c.draw_seed = static_cast<std::uint64_t>(*seed);
    }
    c.curve_server_keys = r.string_or("curve_server_keys", "");
    c.curve_allowed_clients = r.string_or("curve_allowed_clients", "");
    return c;
  });
}

}  // namespace raf::clock
