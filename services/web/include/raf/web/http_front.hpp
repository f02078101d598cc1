// raf-web's HTTP front: cpp-httplib's routing and responses, behind an accept
// loop of our own that bounds what the network can take from it.
//
// httplib's own listener gives every connection a pool thread for as long as
// the peer keeps it open, and queues the rest without bound: 300 idle
// connections, 200 slow clients or 500 event streams took every thread, and
// /api/health stopped answering. Here:
//  - at most `max_connections` connections are served at once, and at most
//    `max_per_client` from one address (event streams included);
//  - a connection idle for `keep_alive_s` is closed, and a request (line,
//    headers, body) must arrive within `request_read_s` however slowly it
//    trickles in;
//  - past a limit the connection is answered by a single "doorman" thread
//    that waits at most `refused_read_s` for the request line: 503 with
//    Retry-After, or for GET /api/health the health document itself, so the
//    health check answers even while the server is full.
#pragma once

#include <httplib.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "raf/result.hpp"

namespace raf::web {

struct ConnectionLimits {
  int max_connections = 64;
  int max_per_client = 16;
  double keep_alive_s = 5;
  double request_read_s = 10;
  double write_timeout_s = 2;
  double refused_read_s = 1;
  int max_refused_pending = 256;
};

struct FrontStats {
  std::uint64_t accepted = 0;
  std::uint64_t refused = 0;         // answered 503 (or health) by the doorman
  std::uint64_t timed_out = 0;       // idle or too slow, closed
  std::uint64_t health_refused = 0;  // health answered by the doorman
};

class LimitedHttpServer : public httplib::Server {
 public:
  // The body of GET /api/health when the doorman answers it.
  using HealthBody = std::function<std::string()>;
  LimitedHttpServer(ConnectionLimits limits, HealthBody health);
  ~LimitedHttpServer() override;

  // Binds and listens (port 0: a free one); the bound port.
  Result<int> bind_listener(const std::string& host, int port);
  // Accepts until shut_down(); call on its own thread, and join it before
  // the server is destroyed.
  void serve();
  // Stops accepting, closes every connection, joins the worker threads.
  void shut_down();
  FrontStats stats() const;
  int active_connections() const;

  // The whole response to `request` (bytes as a client would send them),
  // through the same parser, routes and handlers, without a socket: for the
  // HTTP fuzz target and tests.
  std::string respond_to(const std::string& request);

 private:
  struct Pending {
    int fd;
    std::string peer;
    std::int64_t deadline_ns;
    std::string head;
  };
  bool admit(int fd, const std::string& peer);
  void worker_loop();
  void serve_connection(int fd);
  void doorman_loop();
  void answer_refused(Pending& p);
  void release(const std::string& peer);
  void close_leftovers();

  ConnectionLimits limits_;
  HealthBody health_;
  int listen_fd_ = -1;
  std::atomic<bool> stopping_{false};

  mutable std::mutex mutex_;
  std::condition_variable work_cv_;
  std::deque<std::pair<int, std::string>> work_;  // admitted, not yet picked up
  std::map<std::string, int> per_client_;
  int active_ = 0;
  std::vector<int> open_fds_;  // being served: shut down on stop

  std::mutex pending_mutex_;
  std::vector<Pending> pending_;

  std::atomic<std::uint64_t> accepted_{0}, refused_{0}, timed_out_{0}, health_refused_{0};
  std::vector<std::thread> workers_;
  std::thread doorman_;
};

}  // namespace raf::web
