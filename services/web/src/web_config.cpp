#include "raf/web/web_config.hpp"

#include <sstream>

namespace raf::web {

namespace {

// The value of `key` in the section, or "" when the section or key is absent.
std::string optional_string(const JsonReader& root, const std::string& section,
                            const std::string& key) {
  if (!root.has(section)) return "";
  return root.at(section).string_or(key, "");
}

int positive_integer(const JsonReader& web, const std::string& key, int fallback, int max) {
  int v = web.integer_or(key, fallback);
  if (v < 1 || v > max) web.at(key).fail("must be 1.." + std::to_string(max));
  return v;
}

double positive_number(const JsonReader& web, const std::string& key, double fallback) {
  double v = web.number_or(key, fallback);
  if (!(v > 0 && v <= 1e6)) web.at(key).fail("must be > 0 and at most 1e6");
  return v;
}

double bounded_number(const JsonReader& web, const std::string& key, double fallback, double lo,
                      double hi) {
  double v = web.number_or(key, fallback);
  if (!(v >= lo && v <= hi)) {
    std::ostringstream range;
    range << "must be " << lo << ".." << hi;
    web.at(key).fail(range.str());
  }
  return v;
}

void read_endpoints(const JsonReader& root, const JsonReader& web, WebConfig& c) {
  auto endpoint = [&](const std::string& key, const std::string& section,
                      const std::string& bind_key) {
    std::string bind = optional_string(root, section, bind_key);
    return web.string_or(key, connect_from_bind(bind));
  };
  c.referee_connect = endpoint("referee_connect", "referee", "pub_bind");
  c.referee_cmd_connect = endpoint("referee_cmd_connect", "referee", "cmd_bind");
  c.clock_connect = endpoint("clock_connect", "clock", "pub_bind");
  c.clock_cmd_connect = endpoint("clock_cmd_connect", "clock", "cmd_bind");
  c.camera_connect = endpoint("camera_connect", "camera", "pub_bind");
}

// The display datagram: the web section's port, else the clock's broadcast port.
void read_clock_udp(const JsonReader& root, const JsonReader& web, WebConfig& c) {
  int port = 0;
  std::string mode, address;
  if (root.has("clock") && root.at("clock").has("broadcast")) {
    JsonReader b = root.at("clock").at("broadcast");
    port = b.integer_or("port", 0);
    mode = b.string_or("mode", "");
    address = b.string_or("address", "");
  }
  c.clock_udp_port = web.integer_or("clock_udp_port", port);
  if (c.clock_udp_port < 0 || c.clock_udp_port > 65535)
    web.at("clock_udp_port").fail("must be 0..65535 (0: do not listen)");
  c.clock_udp_group = web.string_or("clock_udp_group", mode == "multicast" ? address : "");
}

WebConfig parse(const JsonReader& root, const Rules& rules) {
  WebConfig c;
  JsonReader web = root.at("web");
  web.only_keys({"http_bind",          "http_port",
                 "referee_connect",    "referee_cmd_connect",
                 "clock_connect",      "clock_cmd_connect",
                 "camera_connect",     "clock_udp_port",
                 "clock_udp_group",    "curve_client_key",
                 "referee_server_key", "clock_server_key",
                 "token_file",         "www_dir",
                 "max_body_bytes",     "max_event_streams",
                 "max_connections",    "max_connections_per_client",
                 "idle_timeout_s",     "request_timeout_s",
                 "heartbeat_s",        "keepalive_s",
                 "command_timeout_ms", "event_log_size",
                 "camera_rate_hz"});
  c.http_bind = web.string_or("http_bind", c.http_bind);
  c.http_port = positive_integer(web, "http_port", c.http_port, 65535);
  read_endpoints(root, web, c);
  read_clock_udp(root, web, c);
  c.curve_client_key = web.string_or("curve_client_key", "");
  c.referee_server_key =
      web.string_or("referee_server_key", optional_string(root, "referee", "curve_server_key"));
  c.clock_server_key =
      web.string_or("clock_server_key", optional_string(root, "clock", "curve_server_keys"));
  c.token_file = web.string_or("token_file", "");
  c.www_dir = web.string_or("www_dir", "");
  c.max_body_bytes = static_cast<std::size_t>(
      positive_integer(web, "max_body_bytes", static_cast<int>(c.max_body_bytes), 1 << 20));
  c.max_event_streams = positive_integer(web, "max_event_streams", c.max_event_streams, 1000);
  c.max_connections = positive_integer(web, "max_connections", c.max_connections, 4096);
  c.max_connections_per_client =
      positive_integer(web, "max_connections_per_client", c.max_connections_per_client, 4096);
  if (c.max_event_streams + 4 > c.max_connections)
    throw KeyError{"web.max_connections", "must be at least web.max_event_streams + 4 (" +
                                              std::to_string(c.max_event_streams + 4) + ")"};
  c.idle_timeout_s = bounded_number(web, "idle_timeout_s", c.idle_timeout_s, 0.1, 300);
  c.request_timeout_s = bounded_number(web, "request_timeout_s", c.request_timeout_s, 0.1, 300);
  c.heartbeat_s = positive_number(web, "heartbeat_s", c.heartbeat_s);
  c.keepalive_s = positive_number(web, "keepalive_s", c.keepalive_s);
  c.command_timeout_ms = positive_integer(web, "command_timeout_ms", c.command_timeout_ms, 60000);
  c.event_log_size = positive_integer(web, "event_log_size", c.event_log_size, 100000);
  c.camera_rate_hz = positive_number(web, "camera_rate_hz", c.camera_rate_hz);
  c.trial_duration_s = rules.trial_duration_s;
  return c;
}

}  // namespace

std::string connect_from_bind(const std::string& bind) {
  const std::string wildcard = "://*:";
  auto pos = bind.find(wildcard);
  if (pos == std::string::npos) return bind;
  return bind.substr(0, pos) + "://127.0.0.1:" + bind.substr(pos + wildcard.size());
}

Result<WebConfig> parse_web_config(const Json& services, const Rules& rules,
                                   const std::string& where) {
  return parse_json<WebConfig>(services, where,
                               [&](const JsonReader& root) { return parse(root, rules); });
}

}  // namespace raf::web
