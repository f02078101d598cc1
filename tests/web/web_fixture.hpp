// The gateway under test as a real process on loopback: the test owns the
// referee's, clock's and camera's publishers, the two command ROUTERs and the
// clock's datagram sender, and talks HTTP to raf-web with httplib's client.
#pragma once

#include <gtest/gtest.h>
#include <httplib.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <zmq.hpp>

#include "raf/json_file.hpp"
#include "raf/proto/all.hpp"
#include "raf/test/process.hpp"
#include "raf/udp.hpp"
#include "raf/zmq_util.hpp"

namespace raf::test {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using namespace std::chrono_literals;

inline bool wait_for(const std::function<bool()>& done, std::chrono::milliseconds timeout) {
  auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (done()) return true;
    std::this_thread::sleep_for(20ms);
  }
  return done();
}

inline int port_of(const std::string& endpoint) {
  return std::stoi(endpoint.substr(endpoint.rfind(':') + 1));
}

struct SseEvent {
  std::string event;
  std::string id;
  std::string data;
};

// Reads /events on a thread and keeps everything it got.
class EventStreamReader {
 public:
  EventStreamReader(int port) : client_("127.0.0.1", port) {
    client_.set_read_timeout(5, 0);
    thread_ = std::thread([this] {
      auto res = client_.Get("/events", [this](const char* data, size_t n) {
        std::lock_guard lock(mutex_);
        text_.append(data, n);
        return !stop_;
      });
      std::lock_guard lock(mutex_);
      status_ = res ? res->status : -1;
      ended_ = true;
    });
  }
  ~EventStreamReader() {
    stop_ = true;
    client_.stop();
    if (thread_.joinable()) thread_.join();
  }
  std::string text() {
    std::lock_guard lock(mutex_);
    return text_;
  }
  bool ended() {
    std::lock_guard lock(mutex_);
    return ended_;
  }
  // Complete events so far (comments and retry lines are skipped).
  std::vector<SseEvent> events() {
    std::vector<SseEvent> out;
    std::string t = text();
    std::size_t start = 0;
    for (std::size_t end; (end = t.find("\n\n", start)) != std::string::npos; start = end + 2) {
      SseEvent e;
      std::stringstream block(t.substr(start, end - start));
      bool any = false;
      for (std::string line; std::getline(block, line);) {
        if (line.rfind("event: ", 0) == 0) e.event = line.substr(7), any = true;
        if (line.rfind("id: ", 0) == 0) e.id = line.substr(4);
        if (line.rfind("data: ", 0) == 0) e.data += line.substr(6), any = true;
      }
      if (any) out.push_back(e);
    }
    return out;
  }
  // The latest event of a name whose JSON data passes `match`.
  std::optional<Json> find(const std::string& name, const std::function<bool(const Json&)>& match) {
    auto all = events();
    for (auto it = all.rbegin(); it != all.rend(); ++it) {
      if (it->event != name) continue;
      Json j = Json::parse(it->data, nullptr, false);
      if (!j.is_discarded() && match(j)) return j;
    }
    return std::nullopt;
  }

 private:
  httplib::Client client_;
  std::mutex mutex_;
  std::string text_;
  std::atomic<bool> stop_{false};
  bool ended_ = false;
  int status_ = 0;
  std::thread thread_;
};

struct GatewayOptions {
  bool with_token = true;
  Json web_overrides = Json::object();
};

class WebGatewayTest : public ::testing::Test {
 protected:
  static constexpr const char* kToken = "test-operator-token-1234";

  void start_gateway(const GatewayOptions& options = {}) {
    bind_peers();
    write_config(options);
    web_ = std::make_unique<PipedProcess>(
        std::vector<std::string>{RAF_WEB_EXE, "--config", config_dir_.string(), "--port", "0",
                                 "--bind", "127.0.0.1", "--log-level", "warn"});
    ASSERT_TRUE(web_->started());
    for (int i = 0; i < 20 && http_port_ == 0; ++i) {
      auto line = web_->read_line(5s);
      ASSERT_TRUE(line) << "raf-web printed no port";
      const std::string prefix = "raf-web listening on port ";
      if (line->rfind(prefix, 0) == 0) http_port_ = std::stoi(line->substr(prefix.size()));
    }
    ASSERT_GT(http_port_, 0);
  }

  void TearDown() override {
    web_.reset();
    std::error_code ec;
    if (!config_dir_.empty()) fs::remove_all(config_dir_, ec);
  }

  httplib::Client client() {
    httplib::Client c("127.0.0.1", http_port_);
    c.set_read_timeout(5, 0);
    return c;
  }

  Json get_json(const std::string& path) {
    auto res = client().Get(path.c_str());
    if (!res || res->status != 200) return Json();
    return Json::parse(res->body, nullptr, false);
  }

  httplib::Result post_command(const std::string& body, const std::optional<std::string>& token,
                               const std::string& type = "application/json") {
    httplib::Headers headers;
    if (token) headers.emplace("X-Raf-Token", *token);
    return client().Post("/api/command", headers, body, type.c_str());
  }

  // Publishes until the gateway's snapshot satisfies `seen` (ZeroMQ's slow
  // joiner drops what is sent before the subscription reaches the publisher).
  bool publish_until(zmq::socket_t& pub, const std::string& topic, const std::string& body,
                     const std::function<bool(const Json&)>& seen) {
    return wait_for(
        [&] {
          raf::send_topic_message(pub, topic, body);
          std::this_thread::sleep_for(30ms);
          return seen(get_json("/api/snapshot"));
        },
        5s);
  }

  void send_datagram(const std::string& data) {
    ASSERT_TRUE(
        udp_sender_->send_to({"127.0.0.1", static_cast<std::uint16_t>(udp_port_)}, data).ok());
  }

  zmq::context_t ctx_{1};
  std::optional<zmq::socket_t> referee_pub_, clock_pub_, camera_pub_, referee_cmd_, clock_cmd_;
  std::optional<UdpSocket> udp_sender_;
  int udp_port_ = 0;
  fs::path config_dir_;
  std::unique_ptr<PipedProcess> web_;
  int http_port_ = 0;

 private:
  zmq::socket_t bound(zmq::socket_type type) {
    auto s = make_socket(ctx_, type, ZmqSettings{});
    s.bind("tcp://127.0.0.1:*");
    return s;
  }

  void bind_peers() {
    referee_pub_.emplace(bound(zmq::socket_type::pub));
    clock_pub_.emplace(bound(zmq::socket_type::pub));
    camera_pub_.emplace(bound(zmq::socket_type::pub));
    referee_cmd_.emplace(bound(zmq::socket_type::router));
    clock_cmd_.emplace(bound(zmq::socket_type::router));
    // A free UDP port: bind port 0, note it, release it for the gateway.
    {
      auto probe = UdpSocket::bind("127.0.0.1", 0);
      ASSERT_TRUE(probe.ok());
      udp_port_ = probe->local_port();
    }
    auto sender = UdpSocket::bind("127.0.0.1", 0);
    ASSERT_TRUE(sender.ok());
    udp_sender_.emplace(std::move(*sender));
  }

  std::string bind_of(zmq::socket_t& s) {
    return "tcp://*:" + std::to_string(port_of(s.get(zmq::sockopt::last_endpoint)));
  }

  void write_config(const GatewayOptions& options) {
    config_dir_ = fs::temp_directory_path() /
                  ("raf-web-test-" + std::to_string(getpid()) + "-" + std::to_string(counter()++));
    fs::create_directories(config_dir_);
    const fs::path src = RAF_SOURCE_DIR "/config";
    for (const char* f : {"field.json", "parts.json", "rules.json"})
      fs::copy_file(src / f, config_dir_ / f, fs::copy_options::overwrite_existing);
    auto services = load_json_file(src / "services.json");
    ASSERT_TRUE(services.ok());
    Json& s = *services;
    s["referee"]["pub_bind"] = bind_of(*referee_pub_);
    s["referee"]["cmd_bind"] = bind_of(*referee_cmd_);
    s["clock"]["pub_bind"] = bind_of(*clock_pub_);
    s["clock"]["cmd_bind"] = bind_of(*clock_cmd_);
    s["camera"]["pub_bind"] = bind_of(*camera_pub_);
    s["clock"]["broadcast"]["port"] = udp_port_;
    s["web"]["heartbeat_s"] = 0.2;
    s["web"]["keepalive_s"] = 0.3;
    s["web"]["command_timeout_ms"] = 1500;
    s["web"]["camera_rate_hz"] = 50;
    if (options.with_token) {
      std::ofstream(config_dir_ / "token") << "  " << kToken << "\n";
      s["web"]["token_file"] = (config_dir_ / "token").string();
    }
    for (const auto& [k, v] : options.web_overrides.items()) s["web"][k] = v;
    // Unsigned test datagrams and plain command sockets (tests/auth covers the keys).
    s["auth"] = {{"insecure", true}};
    std::ofstream(config_dir_ / "services.json") << s.dump(2);
  }

  static int& counter() {
    static int n = 0;
    return n;
  }
};

}  // namespace raf::test
