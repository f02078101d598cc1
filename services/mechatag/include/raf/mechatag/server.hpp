// raf-mechatag's server: a ROUTER socket for many DEALER clients; detection
// runs on worker threads so that the ROUTER thread never waits for it. Each
// reply carries the request id and is sent when ready; a bounded queue
// answers "busy" when full, a passed deadline is answered "expired".
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "raf/command_server.hpp"
#include "raf/mechatag/detector.hpp"
#include "raf/mechatag/grabber.hpp"
#include "raf/zmq_util.hpp"

namespace raf::mechatag {

struct ServerOptions {
  std::string bind = "tcp://*:5571";
  std::size_t queue_capacity = 8;
  int workers = 1;
  // The largest request decoded (larger ones, up to twice this, are answered
  // "error: oversized"; beyond, ZeroMQ drops them unread).
  std::size_t max_message_bytes = 8 * 1024 * 1024;
  // Bytes of requests waiting in the queue: past it a request is "busy",
  // whatever the queue's length, so that large images cannot take the
  // memory (a flood of 7.5 MB requests took 3.75 GB before).
  std::size_t queue_budget_bytes = 64 * 1024 * 1024;
  // Requests a client may have waiting in ZeroMQ's own queue (its pipe's
  // high-water mark): with max_message_bytes, what one client can make the
  // service hold before its TCP connection is held back.
  int client_backlog = 2;
  std::size_t max_pixels = 4096 * 4096;
  ZmqSettings zmq;
  // The operators' endpoint on the same ROUTER: CurveZMQ with the allowed
  // client keys (raf/auth.hpp). Only a request that came through it may
  // `configure`; robots detect on `bind`, without keys. Without
  // operator_curve there is no such endpoint and configure is refused,
  // unless configure_open (insecure: anyone may configure on `bind`).
  std::string operator_bind = "tcp://*:5572";
  std::optional<CurveServerOptions> operator_curve;
  bool configure_open = false;
  // stop(): how long requests being detected may take to be answered.
  std::chrono::milliseconds stop_grace{500};
};

// The "mechatag" section of services.json (router_bind, queue_capacity,
// max_request_bytes, queue_budget_bytes, client_backlog, camera, operator_bind) and its
// "zmq" object, every value type- and range-checked; the error names the key.
struct ServiceSection {
  ServerOptions options;
  std::string camera = "sim";
};
Result<ServiceSection> parse_service_section(const Json& services);

// The operators' endpoint from services.json's auth and the keys folder: with
// keys, operator_curve; insecure (the flag or auth.insecure), configure_open;
// secure without keys, neither (configure is refused, warned about). An
// error only for a bad auth section.
Status load_operator_auth(const Json& services, bool insecure_flag, ServerOptions& options);

struct ServerCounters {
  std::atomic<std::uint64_t> requests{0}, ok{0}, errors{0}, busy{0}, expired{0};
};

class MechaTagServer {
 public:
  MechaTagServer(ServerOptions options, MechaTagConfig config,
                 std::unique_ptr<FrameGrabber> camera);
  ~MechaTagServer();
  MechaTagServer(const MechaTagServer&) = delete;
  MechaTagServer& operator=(const MechaTagServer&) = delete;

  Status start();  // binds, then runs the ROUTER thread and the workers
  // Stops within a second: new and queued requests are answered "error"
  // (stopping), the camera's grab is cancelled, requests being detected are
  // answered when done (their detection takes tens of ms) or, past
  // ServerOptions::stop_grace, "error"; then every thread is joined.
  void stop();
  std::string endpoint() const { return endpoint_; }                    // as bound (tcp://...:port)
  std::string operator_endpoint() const { return operator_endpoint_; }  // empty: none
  const ServerCounters& counters() const { return counters_; }

 private:
  struct Job {
    RouterRequest from;  // its body is dropped once decoded
    proto::MechaTagRequest request;
    std::size_t bytes = 0;  // the request's size, counted against the budget
  };
  Status bind_operator_endpoint();
  void router_loop();
  bool forward_replies();  // false: none was waiting
  void answer_queued_stopping();
  void worker_loop(int index);
  void handle(const RouterRequest& from);
  void reply_now(const RouterRequest& to, const proto::MechaTagReply& reply);
  proto::MechaTagReply run_job(const Job& job);
  proto::MechaTagReply status_reply(const std::string& id);
  proto::MechaTagReply configure_reply(const proto::MechaTagRequest& req);
  std::shared_ptr<const Detector> detector() const;

  ServerOptions options_;
  std::unique_ptr<FrameGrabber> camera_;
  std::mutex camera_mutex_;
  mutable std::mutex detector_mutex_;
  std::shared_ptr<const Detector> detector_;
  MechaTagConfig config_;

  zmq::context_t ctx_{1};
  std::unique_ptr<zmq::socket_t> router_;
  std::unique_ptr<zmq::socket_t> replies_in_;
  std::unique_ptr<ZapHandler> zap_;  // before the context goes
  std::string endpoint_;
  std::string operator_endpoint_;
  std::string inproc_;

  std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::deque<Job> queue_;
  std::size_t queued_bytes_ = 0;
  std::atomic<bool> stopping_{false};
  std::atomic<std::uint64_t> seq_{0};
  std::atomic<int> in_progress_{0};
  std::thread router_thread_;
  std::vector<std::thread> workers_;
  ServerCounters counters_;
};

proto::MechaTagReply make_reply(const std::string& request_id, const std::string& status,
                                std::uint64_t seq);

}  // namespace raf::mechatag
