// raf-web's runtime: the HTTP server (pages, /api/*, /events), the ZeroMQ
// subscriber (referee, clock, camera), the display-datagram listener and the
// command forwarder, around one LiveView and one SseHub. The logic lives in
// LiveView, SseHub and parse_command_body; this class only wires sockets.
#pragma once

#include <atomic>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "raf/command_server.hpp"
#include "raf/result.hpp"
#include "raf/signing.hpp"
#include "raf/udp.hpp"
#include "raf/web/live_view.hpp"
#include "raf/web/sse.hpp"
#include "raf/web/web_config.hpp"
#include "raf/zmq_util.hpp"

namespace httplib {
struct Request;
struct Response;
}  // namespace httplib

namespace raf::web {

class LimitedHttpServer;

struct GatewayOptions {
  WebConfig config;
  ZmqSettings zmq;
  std::filesystem::path www_dir;  // static pages
  std::string token;              // operator token; empty: every command is refused
  Json field;                     // served at /api/field (see field_view)
  // CurveZMQ for the command sockets; nullopt: plain connections.
  std::optional<CurveClientOptions> referee_curve, clock_curve;
  // The clock's public signing key: datagrams that do not verify with it are
  // dropped and counted. nullopt: insecure, unsigned datagrams are taken.
  std::optional<VerifyKey> clock_display_key;
};

class Gateway {
 public:
  explicit Gateway(GatewayOptions options);
  ~Gateway();
  Gateway(const Gateway&) = delete;
  Gateway& operator=(const Gateway&) = delete;

  // Binds HTTP (port 0 picks a free one) and the datagram port, connects the
  // subscriber and starts the threads.
  Status start();
  // Closes every event stream and joins the threads; safe to call twice.
  void stop();
  int http_port() const { return http_port_; }
  // The HTTP front (routes included), e.g. for its respond_to().
  LimitedHttpServer& http() { return *http_; }

 private:
  Status bind_http();
  Status open_subscriber();
  void open_udp();
  void setup_routes();
  void run_subscriber();
  void run_udp();
  void handle_message(const TopicMessage& message);
  void handle_message_safely(const TopicMessage& message);
  void handle_datagram(const std::string& data);
  void publish(const std::vector<Update>& updates);
  void publish_status(std::int64_t now_ns);
  SseMessage snapshot_message(std::int64_t now_ns);
  Json health_json();

  void serve_events(const httplib::Request& req, httplib::Response& res);
  void serve_command(const httplib::Request& req, httplib::Response& res);
  void serve_auth(const httplib::Request& req, httplib::Response& res);
  void serve_standings(httplib::Response& res);

  GatewayOptions options_;
  std::unique_ptr<LimitedHttpServer> http_;
  int http_port_ = 0;
  zmq::context_t ctx_{1};
  std::optional<zmq::socket_t> sub_;
  std::optional<UdpSocket> udp_;

  std::mutex view_mutex_;  // guards view_; taken before the hub's own lock
  LiveView view_;
  SseHub hub_;

  std::atomic<bool> stopping_{false};
  std::atomic<std::uint64_t> commands_refused_{0};
  std::atomic<std::uint64_t> commands_forwarded_{0};
  std::thread http_thread_, sub_thread_, udp_thread_;
};

// Where the static pages are: the explicit folder, else $RAF_WEB_DIR,
// <exe>/../share/raf/www, then the source tree's services/web/www.
std::filesystem::path find_www_dir(const std::string& explicit_dir);

}  // namespace raf::web
