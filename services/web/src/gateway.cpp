#include "raf/web/gateway.hpp"

#include <httplib.h>
#include <spdlog/spdlog.h>

#include <cstdlib>
#include <set>

#include "raf/command_server.hpp"
#include "raf/notify.hpp"
#include "raf/runtime.hpp"
#include "raf/web/commands.hpp"
#include "raf/web/http_front.hpp"

#ifndef RAF_WEB_SOURCE_WWW
#define RAF_WEB_SOURCE_WWW ""
#endif

namespace raf::web {

namespace {

using namespace std::chrono_literals;
constexpr auto kPoll = 100ms;  // every loop wakes this often to see a stop

// Never throws: text from a request (a path with invalid UTF-8, "/%ff") is
// echoed in errors, and a throw from the error handler would end the process.
void reply_json(httplib::Response& res, int status, const Json& body) {
  res.status = status;
  res.set_content(body.dump(-1, ' ', false, Json::error_handler_t::replace), "application/json");
}

void reply_error(httplib::Response& res, int status, const std::string& message) {
  reply_json(res, status, {{"ok", false}, {"error", message}});
}

bool looks_like_www(const std::filesystem::path& dir) {
  std::error_code ec;
  return !dir.empty() && std::filesystem::exists(dir / "index.html", ec);
}

std::filesystem::path exe_dir() {
  std::error_code ec;
  auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path() : p.parent_path();
}

// Logs the first bad message of each kind as a warning and the rest at debug,
// so a flood of junk cannot flood the log.
void log_bad_once(const std::string& kind, const std::string& error) {
  static std::mutex mutex;
  static std::set<std::string> seen;
  std::lock_guard lock(mutex);
  if (seen.insert(kind).second) {
    spdlog::warn("dropped a bad {} message: {} (further ones are logged at debug)", kind, error);
  } else {
    spdlog::debug("dropped a bad {} message: {}", kind, error);
  }
}

// Decodes one message into the view; a decode error is counted, never applied.
template <class T, class Apply>
std::vector<Update> decode_into(LiveView& view, Source source, const std::string& body,
                                std::size_t max_bytes, Apply&& apply) {
  auto decoded = proto::decode<T>(body, max_bytes);
  if (!decoded) {
    view.on_bad_message(source, decoded.error().message);
    log_bad_once(to_string(source), decoded.error().message);
    return {};
  }
  return apply(*decoded);
}

}  // namespace

std::filesystem::path find_www_dir(const std::string& explicit_dir) {
  if (!explicit_dir.empty()) return explicit_dir;
  if (const char* env = std::getenv("RAF_WEB_DIR"); env && *env) return env;
  auto installed = exe_dir() / ".." / "share" / "raf" / "www";
  if (looks_like_www(installed)) return installed;
  return RAF_WEB_SOURCE_WWW;
}

Gateway::Gateway(GatewayOptions options)
    : options_(std::move(options)),
      http_(std::make_unique<LimitedHttpServer>(
          ConnectionLimits{options_.config.max_connections,
                           options_.config.max_connections_per_client,
                           options_.config.idle_timeout_s, options_.config.request_timeout_s},
          [this] { return health_json().dump(-1, ' ', false, Json::error_handler_t::replace); })),
      view_(LiveViewOptions{static_cast<std::size_t>(options_.config.event_log_size),
                            options_.config.camera_rate_hz, options_.config.trial_duration_s}),
      hub_(static_cast<std::size_t>(options_.config.max_event_streams)) {}

Gateway::~Gateway() {
  stop();
}

Status Gateway::start() {
  if (!looks_like_www(options_.www_dir))
    return make_error("no web pages in '" + options_.www_dir.string() +
                      "' (index.html missing; give --www DIR)");
  if (auto s = open_subscriber(); !s) return s;
  open_udp();
  setup_routes();
  if (auto s = bind_http(); !s) return s;
  http_thread_ = std::thread([this] { http_->serve(); });
  sub_thread_ = std::thread([this] { run_subscriber(); });
  if (udp_) udp_thread_ = std::thread([this] { run_udp(); });
  spdlog::info("raf-web: http://{}:{}/ (pages from {}), commands {}", options_.config.http_bind,
               http_port_, options_.www_dir.string(),
               options_.token.empty() ? "disabled (no operator token)" : "need the operator token");
  return Ok{};
}

void Gateway::stop() {
  if (stopping_.exchange(true)) return;
  hub_.close();  // event streams end their chunked responses
  http_->shut_down();
  for (auto* t : {&http_thread_, &sub_thread_, &udp_thread_})
    if (t->joinable()) t->join();
}

Status Gateway::open_subscriber() {
  try {
    sub_.emplace(make_socket(ctx_, zmq::socket_type::sub, options_.zmq));
    const auto& c = options_.config;
    std::set<std::string> endpoints;
    for (const auto& e : {c.referee_connect, c.clock_connect, c.camera_connect})
      if (!e.empty() && endpoints.insert(e).second) sub_->connect(e);
    for (const auto& topic :
         {proto::RefereeState::kTopic, proto::RefereeEvent::kTopic, proto::ClockRun::kTopic})
      sub_->set(zmq::sockopt::subscribe, topic);
    if (!c.camera_connect.empty()) sub_->set(zmq::sockopt::subscribe, proto::Detections::kTopic);
    return Ok{};
  } catch (const zmq::error_t& e) {
    return make_error(std::string("web: cannot connect the subscriber: ") + e.what());
  }
}

// The datagram is optional (the clock.run topic carries the lifecycle too),
// so a port already taken without SO_REUSEPORT is a warning, not a failure.
void Gateway::open_udp() {
  const auto& c = options_.config;
  if (c.clock_udp_port == 0) return;
  auto sock = UdpSocket::bind("0.0.0.0", static_cast<std::uint16_t>(c.clock_udp_port), true);
  if (!sock) {
    spdlog::warn("web: not listening for the clock datagram: {}", sock.error().message);
    return;
  }
  if (!c.clock_udp_group.empty()) {
    if (auto s = sock->join_multicast(c.clock_udp_group); !s)
      spdlog::warn("web: {}", s.error().message);
  }
  udp_.emplace(std::move(*sock));
}

Status Gateway::bind_http() {
  const auto& c = options_.config;
  http_->set_payload_max_length(c.max_body_bytes);
  auto port = http_->bind_listener(c.http_bind, c.http_port);
  if (!port) return port.error();
  http_port_ = *port;
  return Ok{};
}

Json Gateway::health_json() {
  Json status;
  {
    std::lock_guard lock(view_mutex_);
    status = view_.status(mono_ns());
  }
  status["ok"] = true;
  status["streams"] = hub_.streams();
  status["commands_forwarded"] = commands_forwarded_.load();
  status["commands_refused"] = commands_refused_.load();
  const auto front = http_->stats();
  status["http"] = {{"connections", http_->active_connections()},
                    {"accepted", front.accepted},
                    {"refused", front.refused},
                    {"timed_out", front.timed_out}};
  return status;
}

void Gateway::setup_routes() {
  auto& s = *http_;
  // httplib 0.11 cuts every answer to a Range header, a 404's JSON and the
  // API's too, under status 200: "Range: bytes=-1" made /api/health answer
  // "}" (found by the fuzz_http mutations). Nothing here is worth a range,
  // the pages are small, so none is served.
  s.set_pre_routing_handler([](const httplib::Request& req, httplib::Response&) {
    // httplib's own Request object, not const where it lives.
    const_cast<httplib::Request&>(req).ranges.clear();
    return httplib::Server::HandlerResponse::Unhandled;
  });
  s.Get("/events", [this](const auto& req, auto& res) { serve_events(req, res); });
  s.Post("/api/command", [this](const auto& req, auto& res) { serve_command(req, res); });
  s.Get("/api/auth", [this](const auto& req, auto& res) { serve_auth(req, res); });
  s.Get("/api/field", [this](const auto&, auto& res) { reply_json(res, 200, options_.field); });
  s.Get("/api/snapshot", [this](const auto&, auto& res) {
    reply_json(res, 200, Json::parse(snapshot_message(mono_ns()).data));
  });
  s.Get("/api/health", [this](const auto&, auto& res) { reply_json(res, 200, health_json()); });
  s.Get("/api/standings", [this](const auto&, auto& res) { serve_standings(res); });
  s.Get("/api/commands", [](const auto&, auto& res) {
    reply_json(res, 200, {{"commands", known_commands()}, {"token_header", kTokenHeader}});
  });
  s.Get(R"(/api/.*)",
        [](const auto& req, auto& res) { reply_error(res, 404, "no such API: " + req.path); });
  s.set_mount_point("/", options_.www_dir.string());
  s.set_file_extension_and_mimetype_mapping("js", "text/javascript");
  // Errors httplib produces itself (413 too large, 404, 400 bad request line)
  // get a body that says what happened.
  s.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    if (res.status == 413) {
      reply_error(
          res, 413,
          "request body larger than " + std::to_string(options_.config.max_body_bytes) + " bytes");
    } else if (res.status == 404) {
      reply_error(res, 404, "not found: " + req.path);
    } else {
      reply_error(res, res.status, "HTTP error " + std::to_string(res.status));
    }
  });
  s.set_exception_handler([](const auto&, auto& res, std::exception_ptr ep) {
    std::string what = "internal error";
    try {
      if (ep) std::rethrow_exception(ep);
    } catch (const std::exception& e) {
      what = e.what();
    } catch (...) {
    }
    spdlog::error("web: handler failed: {}", what);
    reply_error(res, 500, what);
  });
}

SseMessage Gateway::snapshot_message(std::int64_t now_ns) {
  Json snap;
  {
    std::lock_guard lock(view_mutex_);
    snap = view_.snapshot(now_ns);
  }
  snap["commands_enabled"] = !options_.token.empty();
  snap["token_header"] = kTokenHeader;
  return {"snapshot", hub_.last_id(), snap.dump()};
}

void Gateway::serve_events(const httplib::Request&, httplib::Response& res) {
  std::shared_ptr<SseSubscription> sub;
  {
    // Under the view lock no update can slip between the snapshot and the
    // subscription (publishers hold it while they publish).
    std::lock_guard lock(view_mutex_);
    Json snap = view_.snapshot(mono_ns());
    snap["commands_enabled"] = !options_.token.empty();
    snap["token_header"] = kTokenHeader;
    sub = hub_.subscribe({"snapshot", 0, snap.dump()});
  }
  if (!sub) {
    reply_error(res, 503,
                "too many event streams open (web.max_event_streams = " +
                    std::to_string(options_.config.max_event_streams) + ")");
    return;
  }
  res.set_header("Cache-Control", "no-cache");
  res.set_header("X-Accel-Buffering", "no");
  auto keepalive_ns = static_cast<std::int64_t>(options_.config.keepalive_s * 1e9);
  auto last_comment = std::make_shared<std::int64_t>(mono_ns());
  res.set_chunked_content_provider(
      "text/event-stream",
      [this, sub, keepalive_ns, last_comment](std::size_t offset, httplib::DataSink& sink) {
        auto write = [&](const std::string& text) { return sink.write(text.data(), text.size()); };
        if (offset == 0 && !write(format_sse_retry(1000ms))) return false;
        SseBatch batch = sub->wait(kPoll);
        if (batch.closed) {
          sink.done();
          return true;
        }
        if (batch.resync && !write(format_sse(snapshot_message(mono_ns())))) return false;
        for (const auto& m : batch.messages)
          if (!write(format_sse(m))) return false;
        if (mono_ns() - *last_comment >= keepalive_ns) {
          *last_comment = mono_ns();
          if (!write(format_sse_comment("keep-alive"))) return false;
        }
        return true;
      },
      [this, sub](bool) { hub_.unsubscribe(sub); });
}

void Gateway::serve_auth(const httplib::Request& req, httplib::Response& res) {
  if (options_.token.empty()) {
    reply_error(res, 403, "commands are disabled: no operator token is configured");
  } else if (!token_matches(options_.token, req.get_header_value(kTokenHeader))) {
    reply_error(res, 403, "operator token missing or wrong");
  } else {
    reply_json(res, 200, {{"ok", true}, {"operator", true}});
  }
}

// The event's standings, read from the referee (which computes them from
// its journal): no token needed, they are for the big screen.
void Gateway::serve_standings(httplib::Response& res) {
  proto::CommandRequest request;
  static std::atomic<std::uint64_t> seq{0};
  request.seq = ++seq;
  request.stamp_ns = wall_ns();
  request.id = "web-standings-" + std::to_string(request.seq);
  request.command = "standings";
  request.args = Json::object();
  const auto& c = options_.config;
  auto reply =
      send_command(c.referee_cmd_connect, request, std::chrono::milliseconds(c.command_timeout_ms),
                   options_.referee_curve);
  if (!reply) {
    reply_error(res, 504, "referee: " + reply.error().message);
    return;
  }
  if (!reply->ok) {
    reply_error(res, 502, "referee: " + reply->error.value_or("refused"));
    return;
  }
  reply_json(res, 200, reply->result);
}

void Gateway::serve_command(const httplib::Request& req, httplib::Response& res) {
  // The token comes first: a caller without it learns nothing about commands.
  if (!token_matches(options_.token, req.get_header_value(kTokenHeader))) {
    ++commands_refused_;
    spdlog::warn("web: refused a command from {}: no valid operator token", req.remote_addr);
    reply_error(res, 403,
                options_.token.empty()
                    ? "commands are disabled: no operator token is configured"
                    : std::string("operator token missing or wrong (header ") + kTokenHeader + ")");
    return;
  }
  auto type = req.get_header_value("Content-Type");
  if (type.rfind("application/json", 0) != 0) {
    reply_error(res, 415, "Content-Type must be application/json");
    return;
  }
  auto parsed = parse_command_body(req.body);
  if (!parsed) {
    reply_error(res, http_status(parsed.error().code), parsed.error().message);
    return;
  }
  auto& routed = *parsed;
  static std::atomic<std::uint64_t> seq{0};
  routed.request.seq = ++seq;
  routed.request.stamp_ns = wall_ns();
  routed.request.id = "web-" + std::to_string(routed.request.seq);
  const auto& c = options_.config;
  const std::string& endpoint =
      routed.target == CommandTarget::Referee ? c.referee_cmd_connect : c.clock_cmd_connect;
  spdlog::info("web: {} -> {} {} {}", req.remote_addr, to_string(routed.target),
               routed.request.command, routed.request.args.dump());
  const auto& curve =
      routed.target == CommandTarget::Referee ? options_.referee_curve : options_.clock_curve;
  auto reply = send_command(endpoint, routed.request,
                            std::chrono::milliseconds(c.command_timeout_ms), curve);
  ++commands_forwarded_;
  Json body = {{"target", to_string(routed.target)}, {"command", routed.request.command}};
  if (!reply) {
    body["ok"] = false;
    const std::string& why = reply.error().message;
    body["error"] = std::string(to_string(routed.target)) + ": " + why;
    reply_json(res, why.find("no reply") != std::string::npos ? 504 : 502, body);
    return;
  }
  body["ok"] = reply->ok;
  body["reply"] = proto::to_json_doc(*reply);
  if (!reply->ok) body["error"] = reply->error.value_or("refused");
  reply_json(res, reply->ok ? 200 : 409, body);
}

void Gateway::publish(const std::vector<Update>& updates) {
  for (const auto& u : updates) hub_.publish({u.event, 0, u.data.dump()});
}

void Gateway::publish_status(std::int64_t now_ns) {
  std::lock_guard lock(view_mutex_);
  Json status = view_.status(now_ns);
  status["streams"] = hub_.streams();
  publish({{"status", status}});
}

void Gateway::handle_message(const TopicMessage& m) {
  const std::size_t max = static_cast<std::size_t>(options_.zmq.max_message_bytes);
  const auto now = mono_ns();
  std::lock_guard lock(view_mutex_);
  std::vector<Update> updates;
  if (m.topic == proto::RefereeState::kTopic) {
    updates = decode_into<proto::RefereeState>(
        view_, Source::Referee, m.body, max,
        [&](const auto& v) { return view_.on_referee_state(v, now); });
  } else if (m.topic == proto::RefereeEvent::kTopic) {
    updates = decode_into<proto::RefereeEvent>(
        view_, Source::Referee, m.body, max,
        [&](const auto& v) { return view_.on_referee_event(v, now); });
  } else if (m.topic == proto::ClockRun::kTopic) {
    updates = decode_into<proto::ClockRun>(view_, Source::Clock, m.body, max, [&](const auto& v) {
      return view_.on_clock_run(v, now);
    });
  } else if (m.topic == proto::Detections::kTopic) {
    updates =
        decode_into<proto::Detections>(view_, Source::Camera, m.body, max,
                                       [&](const auto& v) { return view_.on_detections(v, now); });
  }
  publish(updates);
}

// Whatever a peer sends, the subscriber thread goes on (a throw would end raf-web).
void Gateway::handle_message_safely(const TopicMessage& m) {
  try {
    handle_message(m);
  } catch (const std::exception& e) {
    log_bad_once("unhandled", e.what());
  }
}

void Gateway::handle_datagram(const std::string& data) {
  const auto now = mono_ns();
  std::string_view payload = data;
  if (options_.clock_display_key) {
    // Only the clock's datagrams: anyone on the network can send one.
    const auto v = verify_datagram(kClockDisplayDomain, data, *options_.clock_display_key);
    if (v.signature != Signature::Valid) {
      std::lock_guard lock(view_mutex_);
      view_.on_bad_message(Source::ClockUdp, to_string(v.signature));
      log_bad_once("clock_udp signature", to_string(v.signature));
      return;
    }
    payload = v.payload;
  }
  std::lock_guard lock(view_mutex_);
  publish(decode_into<proto::ClockState>(
      view_, Source::ClockUdp, std::string(payload), proto::kClockDatagramMaxBytes,
      [&](const auto& v) { return view_.on_clock_state(v, now); }));
}

void Gateway::run_subscriber() {
  const auto heartbeat_ns = static_cast<std::int64_t>(options_.config.heartbeat_s * 1e9);
  std::int64_t last_status = 0;
  while (!stopping_) {
    notify::watchdog();  // this loop: the gateway's subscriptions and the view's clock
    try {
      auto got = recv_topic_message(*sub_, kPoll);
      if (got.status == RecvStatus::Ok) {
        handle_message_safely(got.message);
      } else if (got.status == RecvStatus::BadFrames) {
        std::lock_guard lock(view_mutex_);
        view_.on_bad_message(Source::Referee, std::to_string(got.frames) + " frames");
        log_bad_once("frames", std::to_string(got.frames) + " frames instead of 2");
      }
    } catch (const zmq::error_t& e) {
      spdlog::error("web: subscriber: {}", e.what());
    }
    const auto now = mono_ns();
    {
      std::lock_guard lock(view_mutex_);
      publish(view_.tick(now));
    }
    if (now - last_status >= heartbeat_ns) {
      publish_status(now);
      last_status = now;
    }
  }
}

void Gateway::run_udp() {
  while (!stopping_) {
    auto datagram = udp_->receive(kPoll, proto::kClockDatagramMaxBytes + 1);
    if (!datagram) continue;
    if (datagram->truncated || datagram->data.size() > proto::kClockDatagramMaxBytes) {
      std::lock_guard lock(view_mutex_);
      view_.on_bad_message(Source::ClockUdp, "datagram larger than 1400 bytes");
      log_bad_once("clock_udp", "datagram larger than 1400 bytes");
      continue;
    }
    try {
      handle_datagram(datagram->data);
    } catch (const std::exception& e) {
      log_bad_once("clock_udp unhandled", e.what());
    }
  }
}

}  // namespace raf::web
