// The gateway's settings, read from the "web" section of services.json; the
// upstream endpoints default to the referee's and clock's own binds on
// loopback, so the shipped config needs no web-specific endpoint at all.
#pragma once

#include <cstdint>
#include <string>

#include "raf/json_file.hpp"
#include "raf/result.hpp"
#include "raf/rules.hpp"

namespace raf::web {

struct WebConfig {
  std::string http_bind = "0.0.0.0";
  int http_port = 8080;

  std::string referee_connect;      // referee PUB (state, events)
  std::string referee_cmd_connect;  // referee ROUTER (score, status)
  std::string clock_connect;        // clock PUB (clock.run)
  std::string clock_cmd_connect;    // clock ROUTER (start_run, ...)
  std::string camera_connect;       // camera PUB (detections); empty: not used
  int clock_udp_port = 0;           // the display datagram; 0: not used
  std::string clock_udp_group;      // multicast group to join, if the clock multicasts

  // CurveZMQ for the command sockets, when the referee or clock restrict them:
  // raf-web's key pair file and each server's public key (a public key file,
  // or the server's key pair file, of which only the public key is read).
  std::string curve_client_key;
  std::string referee_server_key;  // default: referee.curve_server_key
  std::string clock_server_key;    // default: clock.curve_server_keys (the clock's key pair file)

  std::string token_file;  // operator token; empty: commands refused
  std::string www_dir;     // static pages; empty: searched
  std::size_t max_body_bytes = 16 * 1024;
  int max_event_streams = 32;  // concurrent /events clients
  // Connections served at once (event streams included) and from one
  // address; past them a connection gets 503 (GET /api/health is answered).
  int max_connections = 64;
  int max_connections_per_client = 16;
  double idle_timeout_s = 5;      // an idle keep-alive connection is closed
  double request_timeout_s = 10;  // a request must arrive whole within this
  double heartbeat_s = 1.0;       // "status" event period (the page's watchdog feeds on it)
  double keepalive_s = 10.0;      // SSE comment period (for proxies)
  int command_timeout_ms = 2000;  // wait for the referee's or clock's reply
  int event_log_size = 200;       // events kept for late joiners
  double camera_rate_hz = 10.0;   // detections forwarded to browsers at most this often
  double trial_duration_s = 600;  // from rules.json: time left when only clock.run is heard
};

// "tcp://*:5552" -> "tcp://127.0.0.1:5552"; anything else is returned as is.
std::string connect_from_bind(const std::string& bind);

// Parses services.json (the whole document) and, optionally, rules.json.
// Errors name the key, e.g. "web.http_port: must be 1..65535".
Result<WebConfig> parse_web_config(const Json& services, const Rules& rules = Rules{},
                                   const std::string& where = "services.json");

}  // namespace raf::web
