#include "raf/web/http_front.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>

#include "raf/runtime.hpp"

namespace raf::web {

namespace {

constexpr int kKeepAliveRequests = 100;  // requests on one connection before it is closed
constexpr std::size_t kRefusedHeadBytes = 4096;

int poll_ms(double seconds) {
  return static_cast<int>(std::clamp(seconds * 1000.0, 0.0, 3'600'000.0));
}

bool wait_for(int fd, short events, int timeout_ms) {
  pollfd p{fd, events, 0};
  for (;;) {
    const int n = ::poll(&p, 1, timeout_ms);
    if (n < 0 && errno == EINTR) continue;
    return n > 0 && (p.revents & (events | POLLHUP | POLLERR));
  }
}

std::string peer_address(int fd) {
  sockaddr_storage sa{};
  socklen_t len = sizeof sa;
  if (::getpeername(fd, reinterpret_cast<sockaddr*>(&sa), &len) != 0) return "?";
  char host[NI_MAXHOST] = {};
  if (::getnameinfo(reinterpret_cast<sockaddr*>(&sa), len, host, sizeof host, nullptr, 0,
                    NI_NUMERICHOST) != 0)
    return "?";
  return host;
}

void ip_and_port(int fd, bool peer, std::string& ip, int& port) {
  sockaddr_storage sa{};
  socklen_t len = sizeof sa;
  const int rc = peer ? ::getpeername(fd, reinterpret_cast<sockaddr*>(&sa), &len)
                      : ::getsockname(fd, reinterpret_cast<sockaddr*>(&sa), &len);
  if (rc != 0) return;
  char host[NI_MAXHOST] = {}, serv[NI_MAXSERV] = {};
  if (::getnameinfo(reinterpret_cast<sockaddr*>(&sa), len, host, sizeof host, serv, sizeof serv,
                    NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
    ip = host;
    port = std::atoi(serv);
  }
}

// A socket stream whose reads end at a deadline for the whole request, so a
// client that trickles one byte a second cannot hold a thread for long.
class DeadlineStream : public httplib::Stream {
 public:
  DeadlineStream(int fd, const ConnectionLimits& limits) : fd_(fd), limits_(limits) {}
  void start_request() {
    deadline_ns_ = mono_ns() + static_cast<std::int64_t>(limits_.request_read_s * 1e9);
    timed_out_ = false;
  }
  bool timed_out() const { return timed_out_; }

  bool is_readable() const override {
    const std::int64_t left_ns = deadline_ns_ - mono_ns();
    if (left_ns <= 0) {
      timed_out_ = true;
      return false;
    }
    const bool ready = wait_for(fd_, POLLIN, static_cast<int>(left_ns / 1'000'000) + 1);
    if (!ready) timed_out_ = true;
    return ready;
  }
  bool is_writable() const override {
    return wait_for(fd_, POLLOUT, poll_ms(limits_.write_timeout_s));
  }
  ssize_t read(char* ptr, size_t size) override {
    if (!is_readable()) return -1;
    for (;;) {
      const ssize_t n = ::recv(fd_, ptr, size, 0);
      if (n < 0 && errno == EINTR) continue;
      return n;
    }
  }
  ssize_t write(const char* ptr, size_t size) override {
    if (!is_writable()) return -1;
    for (;;) {
      const ssize_t n = ::send(fd_, ptr, size, MSG_NOSIGNAL);
      if (n < 0 && errno == EINTR) continue;
      return n;
    }
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip_and_port(fd_, true, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip_and_port(fd_, false, ip, port);
  }
  socket_t socket() const override { return fd_; }

 private:
  int fd_;
  const ConnectionLimits& limits_;
  std::int64_t deadline_ns_ = 0;
  mutable bool timed_out_ = false;
};

// A request held in memory, the response collected: no socket. Writing
// ends after `for_ns`, as a client that went away, so an event stream ends.
class MemoryStream : public httplib::Stream {
 public:
  MemoryStream(const std::string& in, std::int64_t for_ns)
      : in_(in), until_ns_(mono_ns() + for_ns) {}
  bool is_readable() const override { return pos_ < in_.size(); }
  bool is_writable() const override { return mono_ns() < until_ns_; }
  ssize_t read(char* ptr, size_t size) override {
    const std::size_t n = std::min(size, in_.size() - pos_);
    std::memcpy(ptr, in_.data() + pos_, n);
    pos_ += n;
    return static_cast<ssize_t>(n);
  }
  ssize_t write(const char* ptr, size_t size) override {
    if (!is_writable()) return -1;
    out_.append(ptr, size);
    return static_cast<ssize_t>(size);
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 1;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 2;
  }
  socket_t socket() const override { return INVALID_SOCKET; }
  std::string& out() { return out_; }

 private:
  const std::string& in_;
  std::int64_t until_ns_;
  std::size_t pos_ = 0;
  std::string out_;
};

std::string http_response(int status, const std::string& reason, const std::string& body,
                          const std::string& extra_headers) {
  return "HTTP/1.1 " + std::to_string(status) + " " + reason +
         "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
         "\r\nConnection: close\r\n" + extra_headers + "\r\n" + body;
}

void send_all(int fd, const std::string& data, int timeout_ms) {
  std::size_t sent = 0;
  while (sent < data.size() && wait_for(fd, POLLOUT, timeout_ms)) {
    const ssize_t n = ::send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;
    sent += static_cast<std::size_t>(n);
  }
}

}  // namespace

LimitedHttpServer::LimitedHttpServer(ConnectionLimits limits, HealthBody health)
    : limits_(limits), health_(std::move(health)) {}

Result<int> LimitedHttpServer::bind_listener(const std::string& host, int port) {
  addrinfo hints{}, *found = nullptr;
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  const std::string service = std::to_string(port);
  if (::getaddrinfo(host.empty() ? nullptr : host.c_str(), service.c_str(), &hints, &found) != 0)
    return make_error("web: cannot resolve the HTTP address '" + host + "'");
  int fd = -1;
  for (addrinfo* a = found; a && fd < 0; a = a->ai_next) {
    fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) continue;
    int one = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (::bind(fd, a->ai_addr, a->ai_addrlen) != 0 || ::listen(fd, 128) != 0) {
      ::close(fd);
      fd = -1;
    }
  }
  ::freeaddrinfo(found);
  if (fd < 0) return make_error("web: cannot bind http on " + host + ":" + service + " (in use?)");
  listen_fd_ = fd;
  // httplib's chunked responses (the event streams) end when this is invalid.
  svr_sock_ = fd;
  for (int i = 0; i < limits_.max_connections; ++i)
    workers_.emplace_back([this] { worker_loop(); });
  doorman_ = std::thread([this] { doorman_loop(); });
  sockaddr_storage sa{};
  socklen_t len = sizeof sa;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&sa), &len);
  if (sa.ss_family == AF_INET6) return ntohs(reinterpret_cast<sockaddr_in6*>(&sa)->sin6_port);
  return ntohs(reinterpret_cast<sockaddr_in*>(&sa)->sin_port);
}

void LimitedHttpServer::serve() {
  while (!stopping_) {
    if (!wait_for(listen_fd_, POLLIN, 100)) continue;
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (fd < 0) continue;
    ++accepted_;
    const std::string peer = peer_address(fd);
    if (admit(fd, peer)) continue;
    ++refused_;
    std::lock_guard lock(pending_mutex_);
    if (!pending_.empty() && static_cast<int>(pending_.size()) >= limits_.max_refused_pending) {
      // The doorman is full: the oldest waiting connection makes room (a 503
      // without reading its request), so that a new one, a health check
      // among them, is always read.
      send_all(
          pending_.front().fd,
          http_response(503, "Service Unavailable",
                        R"({"ok":false,"error":"too many connections"})", "Retry-After: 1\r\n"),
          0);
      ::close(pending_.front().fd);
      pending_.erase(pending_.begin());
    }
    pending_.push_back(
        {fd, peer, mono_ns() + static_cast<std::int64_t>(limits_.refused_read_s * 1e9), ""});
  }
  close_leftovers();
}

// After the threads are gone: what was accepted but never served.
void LimitedHttpServer::close_leftovers() {
  {
    std::lock_guard lock(mutex_);
    for (auto& [fd, peer] : work_) ::close(fd);
    work_.clear();
  }
  std::lock_guard lock(pending_mutex_);
  for (auto& p : pending_) ::close(p.fd);
  pending_.clear();
}

bool LimitedHttpServer::admit(int fd, const std::string& peer) {
  std::lock_guard lock(mutex_);
  if (active_ >= limits_.max_connections || per_client_[peer] >= limits_.max_per_client) {
    if (per_client_[peer] == 0) per_client_.erase(peer);
    return false;
  }
  ++active_;
  ++per_client_[peer];
  work_.emplace_back(fd, peer);
  work_cv_.notify_one();
  return true;
}

void LimitedHttpServer::release(const std::string& peer) {
  std::lock_guard lock(mutex_);
  --active_;
  if (--per_client_[peer] <= 0) per_client_.erase(peer);
}

void LimitedHttpServer::worker_loop() {
  while (true) {
    std::pair<int, std::string> job;
    {
      std::unique_lock lock(mutex_);
      work_cv_.wait(lock, [this] { return stopping_ || !work_.empty(); });
      if (work_.empty()) return;  // stopping
      job = std::move(work_.front());
      work_.pop_front();
      open_fds_.push_back(job.first);
    }
    serve_connection(job.first);
    {
      std::lock_guard lock(mutex_);
      open_fds_.erase(std::find(open_fds_.begin(), open_fds_.end(), job.first));
    }
    ::close(job.first);
    release(job.second);
  }
}

void LimitedHttpServer::serve_connection(int fd) {
  DeadlineStream stream(fd, limits_);
  for (int n = 1; n <= kKeepAliveRequests && !stopping_; ++n) {
    if (!wait_for(fd, POLLIN, poll_ms(limits_.keep_alive_s))) {
      ++timed_out_;  // idle
      return;
    }
    stream.start_request();
    bool closed = false;
    const bool ok =
        process_request(stream, n == kKeepAliveRequests, closed, [](httplib::Request&) {});
    if (stream.timed_out()) {
      ++timed_out_;  // too slow: httplib answered 400, and the connection ends
      return;
    }
    if (!ok || closed) return;
  }
}

void LimitedHttpServer::answer_refused(Pending& p) {
  const auto line_end = p.head.find("\r\n");
  const std::string line = p.head.substr(0, line_end);
  const bool health =
      line.rfind("GET /api/health ", 0) == 0 || line.rfind("GET /api/health?", 0) == 0;
  std::string reply;
  if (health && health_) {
    ++health_refused_;
    reply = http_response(200, "OK", health_(), "");
  } else {
    reply = http_response(503, "Service Unavailable",
                          R"({"ok":false,"error":"too many connections (web.max_connections = )" +
                              std::to_string(limits_.max_connections) +
                              ", web.max_connections_per_client = " +
                              std::to_string(limits_.max_per_client) + R"(); try again"})",
                          "Retry-After: 1\r\n");
  }
  send_all(p.fd, reply, poll_ms(std::min(0.2, limits_.write_timeout_s)));
  ::close(p.fd);
}

void LimitedHttpServer::doorman_loop() {
  while (!stopping_) {
    std::vector<Pending> work;
    {
      std::lock_guard lock(pending_mutex_);
      work.swap(pending_);
    }
    if (work.empty()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      continue;
    }
    std::vector<pollfd> fds;
    for (const auto& p : work) fds.push_back({p.fd, POLLIN, 0});
    ::poll(fds.data(), fds.size(), 20);
    std::vector<Pending> still;
    const auto now = mono_ns();
    for (std::size_t i = 0; i < work.size(); ++i) {
      auto& p = work[i];
      if (fds[i].revents & (POLLIN | POLLHUP | POLLERR)) {
        char buf[1024];
        const ssize_t n = ::recv(p.fd, buf, sizeof buf, MSG_DONTWAIT);
        if (n <= 0) {
          ::close(p.fd);  // gone
          continue;
        }
        p.head.append(buf, static_cast<std::size_t>(std::min<ssize_t>(
                               n, static_cast<ssize_t>(kRefusedHeadBytes - p.head.size()))));
      }
      if (p.head.find("\r\n") != std::string::npos || p.head.size() >= kRefusedHeadBytes ||
          now >= p.deadline_ns) {
        answer_refused(p);
      } else {
        still.push_back(std::move(p));
      }
    }
    std::lock_guard lock(pending_mutex_);
    pending_.insert(pending_.end(), std::make_move_iterator(still.begin()),
                    std::make_move_iterator(still.end()));
  }
}

void LimitedHttpServer::shut_down() {
  if (stopping_.exchange(true)) return;
  svr_sock_ = INVALID_SOCKET;  // ends the event streams' chunked responses
  {
    std::lock_guard lock(mutex_);
    for (int fd : open_fds_) ::shutdown(fd, SHUT_RDWR);  // wakes blocked reads
    work_cv_.notify_all();
  }
  for (auto& w : workers_)
    if (w.joinable()) w.join();
  workers_.clear();
  if (doorman_.joinable()) doorman_.join();
  close_leftovers();
}

LimitedHttpServer::~LimitedHttpServer() {
  shut_down();
  // serve() has returned by now (its thread is joined first).
  if (listen_fd_ >= 0) ::close(listen_fd_);
}

std::string LimitedHttpServer::respond_to(const std::string& request) {
  MemoryStream stream(request, 300'000'000);
  bool closed = false;
  process_request(stream, true, closed, [](httplib::Request&) {});
  return std::move(stream.out());
}

FrontStats LimitedHttpServer::stats() const {
  return {accepted_.load(), refused_.load(), timed_out_.load(), health_refused_.load()};
}

int LimitedHttpServer::active_connections() const {
  std::lock_guard lock(mutex_);
  return active_;
}

}  // namespace raf::web
