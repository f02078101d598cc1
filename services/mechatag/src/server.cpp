#include "raf/mechatag/server.hpp"

#include "raf/auth.hpp"

#include <spdlog/spdlog.h>

#include "raf/mechatag/codec.hpp"
#include "raf/notify.hpp"
#include "raf/runtime.hpp"

namespace raf::mechatag {

namespace {

// The request id of a message that did not decode, when it has a readable one.
std::string salvage_request_id(const std::string& body, std::size_t max_bytes) {
  if (body.size() > max_bytes) return "";
  const auto j = Json::parse(body, nullptr, false);
  if (j.is_object() && j.contains("request_id") && j["request_id"].is_string())
    return j["request_id"].get<std::string>();
  return "";
}

// A request this large carries an image; status and configure are small.
constexpr std::size_t kSmallRequestBytes = 64 * 1024;

// The request id without parsing the message (a plain "request_id": "..."
// string of at most 128 characters), for answering "busy" to a large
// request without the cost of decoding it.
std::string quick_request_id(const std::string& body) {
  const std::string key = "\"request_id\"";
  auto at = body.find(key);
  if (at == std::string::npos) return "";
  at = body.find_first_not_of(" \t\r\n:", at + key.size());
  if (at == std::string::npos || body[at] != '"') return "";
  const auto end = body.find('"', at + 1);
  if (end == std::string::npos || end - at - 1 > 128) return "";
  const std::string id = body.substr(at + 1, end - at - 1);
  return id.find('\\') == std::string::npos ? id : "";
}

bool deadline_passed(const proto::MechaTagRequest& r) {
  return r.deadline_ns && *r.deadline_ns < wall_ns();
}

// A ROUTER iteration reads at most this many requests before it forwards the
// finished replies again (decoding an 8 MB request takes tens of ms).
constexpr int kRequestBatch = 8;

template <class T>
T bounded_integer(const Json& section, const std::string& key, std::int64_t lo, std::int64_t hi,
                  T fallback) {
  if (!section.contains(key)) return fallback;
  const Json& v = section.at(key);
  if (!v.is_number_integer())
    throw KeyError{"mechatag." + key, std::string("expected an integer, got ") + v.type_name()};
  auto value = json_integer_in(v, lo, hi);
  if (!value)
    throw KeyError{"mechatag." + key, "must be " + std::to_string(lo) + ".." + std::to_string(hi) +
                                          ", got " + v.dump()};
  return static_cast<T>(*value);
}

std::string string_setting(const Json& section, const std::string& key, std::string fallback) {
  if (!section.contains(key)) return fallback;
  const Json& v = section.at(key);
  if (!v.is_string())
    throw KeyError{"mechatag." + key, std::string("expected a string, got ") + v.type_name()};
  return v.get<std::string>();
}

}  // namespace

Result<ServiceSection> parse_service_section(const Json& services) {
  ServiceSection out;
  auto& o = out.options;
  if (!services.is_object()) return make_error("expected an object");
  auto zmq = ZmqSettings::parse(services.value("zmq", Json()));
  if (!zmq) return zmq.error();
  o.zmq = *zmq;
  o.max_message_bytes = static_cast<std::size_t>(o.zmq.max_message_bytes);
  const Json section = services.value("mechatag", Json::object());
  if (!section.is_object()) return make_error("mechatag: expected an object");
  // A misspelt key must not be a setting that silently does nothing.
  for (const auto& [key, value] : section.items())
    if (key != "router_bind" && key != "operator_bind" && key != "camera" &&
        key != "queue_capacity" && key != "max_request_bytes" && key != "queue_budget_bytes" &&
        key != "client_backlog")
      return make_error("mechatag." + key + ": unknown key", ErrorCode::Config);
  try {
    o.bind = string_setting(section, "router_bind", o.bind);
    o.operator_bind = string_setting(section, "operator_bind", o.operator_bind);
    out.camera = string_setting(section, "camera", out.camera);
    o.queue_capacity = bounded_integer(section, "queue_capacity", 1, 1024, o.queue_capacity);
    o.max_message_bytes = bounded_integer(section, "max_request_bytes", 1024,
                                          std::int64_t{256} << 20, o.max_message_bytes);
    o.queue_budget_bytes = bounded_integer(section, "queue_budget_bytes", std::int64_t{1} << 20,
                                           std::int64_t{4} << 30, o.queue_budget_bytes);
    o.client_backlog = bounded_integer(section, "client_backlog", 1, 1000, o.client_backlog);
  } catch (const KeyError& e) {
    return make_error(e.key + ": " + e.reason);
  }
  return out;
}

Status load_operator_auth(const Json& services, bool insecure_flag, ServerOptions& options) {
  auto auth = auth_settings(services, insecure_flag, "MechaTag's configure is");
  if (!auth) return auth.error();
  options.configure_open = auth->insecure;
  if (auth->insecure) return Ok{};
  auto curve = server_curve(*auth, "mechatag");
  if (!curve) {
    spdlog::warn("raf-mechatag: configure is refused (robots still detect): {}",
                 curve.error().message);
    return Ok{};
  }
  options.operator_curve = *curve;
  return Ok{};
}

proto::MechaTagReply make_reply(const std::string& request_id, const std::string& status,
                                std::uint64_t seq) {
  proto::MechaTagReply r;
  r.seq = seq;
  r.stamp_ns = wall_ns();
  r.request_id = request_id;
  r.status = status;
  return r;
}

MechaTagServer::MechaTagServer(ServerOptions options, MechaTagConfig config,
                               std::unique_ptr<FrameGrabber> camera)
    : options_(std::move(options)),
      camera_(std::move(camera)),
      detector_(std::make_shared<const Detector>(config)),
      config_(std::move(config)) {}

MechaTagServer::~MechaTagServer() {
  stop();
}

Status MechaTagServer::start() {
  try {
    ZmqSettings z = options_.zmq;
    // ZeroMQ drops larger messages silently; up to twice the limit we can
    // still read them and answer "oversized".
    z.max_message_bytes = static_cast<std::int64_t>(2 * options_.max_message_bytes);
    // ZeroMQ queues up to rcvhwm messages per client in memory; a small
    // backlog makes a flooding client wait on its TCP connection instead.
    z.rcvhwm = options_.client_backlog;
    router_ = std::make_unique<zmq::socket_t>(make_socket(ctx_, zmq::socket_type::router, z));
    router_->set(zmq::sockopt::router_mandatory, 0);
    router_->bind(options_.bind);
    endpoint_ = router_->get(zmq::sockopt::last_endpoint);
    if (auto st = bind_operator_endpoint(); !st) return st;
    inproc_ = "inproc://mechatag-replies-" + std::to_string(reinterpret_cast<std::uintptr_t>(this));
    replies_in_ = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::pull);
    replies_in_->set(zmq::sockopt::linger, 0);
    replies_in_->bind(inproc_);
  } catch (const zmq::error_t& e) {
    return make_error("mechatag: cannot bind " + options_.bind + ": " + e.what());
  }
  stopping_ = false;
  router_thread_ = std::thread([this] { router_loop(); });
  for (int i = 0; i < std::max(1, options_.workers); ++i)
    workers_.emplace_back([this, i] { worker_loop(i); });
  spdlog::info("raf-mechatag: ROUTER on {}, {} worker(s), queue {}, camera {}", endpoint_,
               workers_.size(), options_.queue_capacity, camera_ ? camera_->describe() : "none");
  return Ok{};
}

// The socket's options apply to the binds made after them: `bind` stays
// open (NULL mechanism, no ZAP), this endpoint is Curve with the allow-list.
Status MechaTagServer::bind_operator_endpoint() {
  if (!options_.operator_curve || options_.operator_bind.empty()) return Ok{};
  auto zap = ZapHandler::start(ctx_, *options_.operator_curve);
  if (!zap) return zap.error();
  zap_ = std::move(*zap);
  ZapHandler::make_curve_server(*router_, *options_.operator_curve);
  try {
    router_->bind(options_.operator_bind);
  } catch (const zmq::error_t& e) {
    return make_error("mechatag: cannot bind the operators' endpoint " + options_.operator_bind +
                      ": " + e.what());
  }
  operator_endpoint_ = router_->get(zmq::sockopt::last_endpoint);
  spdlog::info("raf-mechatag: operators (configure) on {} with {} client key(s)",
               operator_endpoint_, zap_->allowed());
  return Ok{};
}

void MechaTagServer::stop() {
  if (stopping_.exchange(true)) return;
  if (camera_) camera_->cancel();
  queue_cv_.notify_all();
  // The ROUTER thread answers what is queued and drains what is being
  // detected (up to stop_grace); the workers end after their current job.
  if (router_thread_.joinable()) router_thread_.join();
  for (auto& w : workers_)
    if (w.joinable()) w.join();
  workers_.clear();
  replies_in_.reset();
  // The last answers are still in the socket's queue: let them go out.
  if (router_) router_->set(zmq::sockopt::linger, 200);
  router_.reset();
}

std::shared_ptr<const Detector> MechaTagServer::detector() const {
  std::lock_guard lock(detector_mutex_);
  return detector_;
}

void MechaTagServer::reply_now(const RouterRequest& to, const proto::MechaTagReply& reply) {
  if (reply.status == "ok") ++counters_.ok;
  if (reply.status == "error") ++counters_.errors;
  if (reply.status == "busy") ++counters_.busy;
  if (reply.status == "expired") ++counters_.expired;
  send_router_reply(*router_, to, proto::encode(reply));
}

bool MechaTagServer::forward_replies() {
  bool any = false;
  while (true) {
    std::vector<zmq::message_t> frames;
    zmq::message_t m;
    while (replies_in_->recv(m, zmq::recv_flags::dontwait)) {
      const bool more = m.more();
      frames.push_back(std::move(m));
      if (!more) break;
    }
    if (frames.size() != 3) return any;
    RouterRequest to;
    to.routing_id = frames[0].to_string();
    to.has_delimiter = frames[1].to_string() == "1";
    send_router_reply(*router_, to, frames[2].to_string());
    any = true;
  }
}

void MechaTagServer::answer_queued_stopping() {
  std::deque<Job> queued;
  {
    std::lock_guard lock(queue_mutex_);
    queued.swap(queue_);
    queued_bytes_ = 0;
  }
  for (const auto& job : queued) {
    auto r = make_reply(job.request.request_id, "error", ++seq_);
    r.error = "the service is stopping";
    reply_now(job.from, r);
  }
}

void MechaTagServer::router_loop() {
  while (!stopping_) {
    notify::watchdog();  // this loop: every request and reply passes through it
    zmq::pollitem_t items[] = {{static_cast<void*>(*router_), 0, ZMQ_POLLIN, 0},
                               {static_cast<void*>(*replies_in_), 0, ZMQ_POLLIN, 0}};
    try {
      zmq::poll(items, 2, std::chrono::milliseconds(50));
    } catch (const zmq::error_t&) {
      continue;  // EINTR from a signal
    }
    // Finished jobs first: a reply waiting costs the client more than a new request.
    forward_replies();
    for (int i = 0; i < kRequestBatch; ++i) {
      auto req = recv_router_request(*router_, std::chrono::milliseconds(0));
      if (!req) break;
      handle(*req);
    }
  }
  // Stopping: every request gets an answer or, past the grace, is dropped
  // with the socket (the client's own timeout then applies).
  answer_queued_stopping();
  const auto give_up = std::chrono::steady_clock::now() + options_.stop_grace;
  while (in_progress_ > 0 && std::chrono::steady_clock::now() < give_up) {
    zmq::pollitem_t items[] = {{static_cast<void*>(*replies_in_), 0, ZMQ_POLLIN, 0}};
    try {
      zmq::poll(items, 1, std::chrono::milliseconds(10));
    } catch (const zmq::error_t&) {
    }
    forward_replies();
    while (auto req = recv_router_request(*router_, std::chrono::milliseconds(0))) {
      auto r = make_reply("", "error", ++seq_);
      const auto decoded =
          proto::decode<proto::MechaTagRequest>(req->body, options_.max_message_bytes);
      if (decoded) r.request_id = decoded->request_id;
      r.error = "the service is stopping";
      reply_now(*req, r);
    }
  }
  forward_replies();
}

void MechaTagServer::handle(const RouterRequest& from) {
  ++counters_.requests;
  if (from.body.size() > options_.max_message_bytes) {
    // Not even parsed: its size is the whole answer.
    auto r = make_reply("", "error", ++seq_);
    r.error = "(message): oversized: " + std::to_string(from.body.size()) +
              " bytes, more than the limit of " + std::to_string(options_.max_message_bytes);
    return reply_now(from, r);
  }
  if (from.body.size() > kSmallRequestBytes) {
    // A large request when the queue cannot take it: "busy" at once, without
    // decoding megabytes, so a flood of images leaves time for the others.
    std::string full;
    {
      std::lock_guard lock(queue_mutex_);
      if (queue_.size() >= options_.queue_capacity ||
          (!queue_.empty() && queued_bytes_ + from.body.size() > options_.queue_budget_bytes))
        full = "queue full (" + std::to_string(queue_.size()) + " requests, " +
               std::to_string(queued_bytes_) + " bytes waiting)";
    }
    if (!full.empty()) {
      auto r = make_reply(quick_request_id(from.body), "busy", ++seq_);
      r.error = full;
      return reply_now(from, r);
    }
  }
  const auto decoded = proto::decode<proto::MechaTagRequest>(from.body, options_.max_message_bytes);
  if (!decoded) {
    auto r = make_reply(salvage_request_id(from.body, options_.max_message_bytes), "error", ++seq_);
    r.error = decoded.error().message;
    spdlog::debug("raf-mechatag: bad request: {}", *r.error);
    reply_now(from, r);
    return;
  }
  const auto& req = *decoded;
  if (req.op == "status") return reply_now(from, status_reply(req.request_id));
  if (req.op == "configure") {
    // Robots detect; changing how every later request is answered takes an
    // operator's key (the ZAP handler named the connection).
    if (from.user_id.empty() && !options_.configure_open) {
      auto r = make_reply(req.request_id, "error", ++seq_);
      r.error =
          "configure needs an operator key: send it to the operators' endpoint "
          "(services.json mechatag.operator_bind) with a client key of the keys folder";
      return reply_now(from, r);
    }
    spdlog::info("raf-mechatag: configure by {}: {}",
                 from.user_id.empty() ? "unauthenticated" : from.user_id, req.config.dump());
    return reply_now(from, configure_reply(req));
  }
  if (req.op == "detect_image" && !req.image) {
    auto r = make_reply(req.request_id, "error", ++seq_);
    r.error = "image: detect_image needs an image";
    return reply_now(from, r);
  }
  if (deadline_passed(req)) return reply_now(from, make_reply(req.request_id, "expired", ++seq_));
  const std::size_t bytes = from.body.size();
  std::string full;
  {
    std::lock_guard lock(queue_mutex_);
    if (queue_.size() >= options_.queue_capacity) {
      full = "queue full (" + std::to_string(options_.queue_capacity) + " requests waiting)";
    } else if (queued_bytes_ + bytes > options_.queue_budget_bytes && !queue_.empty()) {
      full = "queue full (" + std::to_string(queued_bytes_) + " bytes of requests waiting, " +
             "budget " + std::to_string(options_.queue_budget_bytes) + ")";
    } else {
      RouterRequest to{from.routing_id, from.has_delimiter, "", from.user_id};
      queue_.push_back(Job{std::move(to), req, bytes});
      queued_bytes_ += bytes;
      queue_cv_.notify_one();
      return;
    }
  }
  auto r = make_reply(req.request_id, "busy", ++seq_);
  r.error = full;
  reply_now(from, r);
}

proto::MechaTagReply MechaTagServer::status_reply(const std::string& id) {
  auto r = make_reply(id, "ok", ++seq_);
  std::size_t depth, bytes;
  {
    std::lock_guard lock(queue_mutex_);
    depth = queue_.size();
    bytes = queued_bytes_;
  }
  r.info = {{"camera", camera_ ? camera_->describe() : "none"},
            {"queue_depth", depth},
            {"queue_capacity", options_.queue_capacity},
            {"queue_bytes", bytes},
            {"queue_budget_bytes", options_.queue_budget_bytes},
            {"in_progress", in_progress_.load()},
            {"workers", workers_.size()},
            {"requests", counters_.requests.load()},
            {"ok", counters_.ok.load()},
            {"errors", counters_.errors.load()},
            {"busy", counters_.busy.load()},
            {"expired", counters_.expired.load()},
            {"detector", to_json(detector()->config().detector)}};
  return r;
}

proto::MechaTagReply MechaTagServer::configure_reply(const proto::MechaTagRequest& req) {
  auto current = detector();
  auto params = apply_detector_overrides(current->config().detector, req.config);
  if (!params) {
    auto r = make_reply(req.request_id, "error", ++seq_);
    r.error = params.error().message;
    return r;
  }
  MechaTagConfig cfg = current->config();
  cfg.detector = *params;
  {
    std::lock_guard lock(detector_mutex_);
    detector_ = std::make_shared<const Detector>(cfg);
  }
  auto r = make_reply(req.request_id, "ok", ++seq_);
  r.info = {{"detector", to_json(*params)}};
  return r;
}

proto::MechaTagReply MechaTagServer::run_job(const Job& job) {
  const auto& req = job.request;
  if (deadline_passed(req)) return make_reply(req.request_id, "expired", ++seq_);
  cv::Mat image;
  std::optional<Intrinsics> intrinsics;
  if (req.op == "detect_image") {
    auto img = decode_image(*req.image, options_.max_pixels);
    if (!img) {
      auto r = make_reply(req.request_id, "error", ++seq_);
      r.error = img.error().message;
      return r;
    }
    image = *img;
  } else {
    if (!camera_) {
      auto r = make_reply(req.request_id, "error", ++seq_);
      r.error = "detect: the service has no camera";
      return r;
    }
    std::lock_guard lock(camera_mutex_);
    auto frame = camera_->grab();
    if (!frame) {
      auto r = make_reply(req.request_id, "error", ++seq_);
      r.error = frame.error().message;
      return r;
    }
    image = *frame;
    intrinsics = camera_->intrinsics();
  }
  if (req.intrinsics) intrinsics = *req.intrinsics;
  const auto det = detector();
  if (!intrinsics && image.cols == det->config().camera.width_px &&
      image.rows == det->config().camera.height_px)
    intrinsics = default_intrinsics(det->config().camera);
  const auto result = det->detect(image, intrinsics);
  if (deadline_passed(req)) return make_reply(req.request_id, "expired", ++seq_);
  auto r = make_reply(req.request_id, "ok", ++seq_);
  r.result = to_proto(result);
  if (!result.found) r.info = {{"failure", result.failure}};
  return r;
}

void MechaTagServer::worker_loop(int index) {
  zmq::socket_t out(ctx_, zmq::socket_type::push);
  out.set(zmq::sockopt::linger, 0);
  out.connect(inproc_);
  spdlog::debug("raf-mechatag: worker {} up", index);
  while (true) {
    Job job;
    {
      std::unique_lock lock(queue_mutex_);
      queue_cv_.wait_for(lock, std::chrono::milliseconds(100),
                         [this] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      if (queue_.empty()) continue;
      job = std::move(queue_.front());
      queue_.pop_front();
      queued_bytes_ -= job.bytes;
      ++in_progress_;
    }
    proto::MechaTagReply reply;
    try {
      reply = run_job(job);
    } catch (const std::exception& e) {
      reply = make_reply(job.request.request_id, "error", ++seq_);
      reply.error = std::string("internal: ") + e.what();
    }
    if (reply.status == "ok") ++counters_.ok;
    if (reply.status == "error") ++counters_.errors;
    if (reply.status == "expired") ++counters_.expired;
    const std::string body = proto::encode(reply);
    out.send(zmq::buffer(job.from.routing_id), zmq::send_flags::sndmore);
    const char* delimiter = job.from.has_delimiter ? "1" : "0";
    out.send(zmq::buffer(delimiter, 1), zmq::send_flags::sndmore);
    out.send(zmq::buffer(body), zmq::send_flags::none);
    --in_progress_;  // after the send: the ROUTER thread drains until zero
  }
}

}  // namespace raf::mechatag
