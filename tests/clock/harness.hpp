// Test harness for the clock's integration tests: free ports, a private copy
// of the shipped config with loopback endpoints, child processes that are
// always stopped (even when an assertion fails), a command client, socat as
// the foreign robot client, and a UDP relay that loses datagrams on purpose.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "raf/command_server.hpp"
#include "raf/json_file.hpp"
#include "raf/test/ports.hpp"
#include "raf/test/process.hpp"
#include "raf/udp.hpp"

namespace clock_test {

namespace fs = std::filesystem;
using raf::Json;
using Clock = std::chrono::steady_clock;

inline double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

using raf::test::free_port;
using raf::test::PipedProcess;
using raf::test::Process;

inline std::string bin(const std::string& name) {
  return std::string(RAF_BINARY_DIR) + "/services/clock/" + name;
}

// A temporary folder with the shipped config, patched to loopback ports.
struct TestRig {
  fs::path dir;
  std::uint16_t robot_port = free_port(SOCK_DGRAM);
  std::uint16_t display_port = free_port(SOCK_DGRAM);
  std::uint16_t pub_port = free_port();
  std::uint16_t cmd_port = free_port();
  std::uint16_t referee_port = free_port();

  explicit TestRig(const std::string& name) {
    dir = fs::temp_directory_path() / ("raf_clock_it_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    fs::copy(fs::path(RAF_SOURCE_DIR) / "config", dir / "config", fs::copy_options::recursive);
    patch(display_port);
  }
  ~TestRig() {
    std::error_code ec;  // a child still closing its journal must not abort the test run
    fs::remove_all(dir, ec);
  }

  fs::path config() const { return dir / "config"; }
  fs::path journal() const { return dir / "clock.sqlite"; }
  std::string cmd_endpoint() const { return "tcp://127.0.0.1:" + std::to_string(cmd_port); }
  std::string pub_endpoint() const { return "tcp://127.0.0.1:" + std::to_string(pub_port); }
  std::string referee_endpoint() const { return "tcp://127.0.0.1:" + std::to_string(referee_port); }

  // Points the display datagrams at `to_port` (e.g. a relay) by unicast.
  void patch(std::uint16_t to_port) {
    Json services = raf::load_json_file(config() / "services.json").value();
    Json& c = services["clock"];
    c["pub_bind"] = pub_endpoint();
    c["cmd_bind"] = cmd_endpoint();
    c["referee_connect"] = referee_endpoint();
    c["journal"] = journal().string();
    c["robot_udp_bind"] = "127.0.0.1";
    c["broadcast"] = {{"mode", "unicast"},
                      {"address", "127.0.0.1"},
                      {"port", to_port},
                      {"targets", {{{"address", "127.0.0.1"}, {"port", to_port}}}},
                      {"rate_hz", 10}};
    // These tests are about the clock, not its keys (tests/auth covers them).
    services["auth"] = {{"insecure", true}};
    std::ofstream(config() / "services.json") << services.dump(1);
    Json rules = raf::load_json_file(config() / "rules.json").value();
    rules["robot_protocol"]["port"] = robot_port;
    std::ofstream(config() / "rules.json") << rules.dump(1);
  }
};

// SIGTERM, and how long the child took to exit.
inline double stop_seconds(Process& p) {
  const auto t = Clock::now();
  p.stop(SIGTERM);
  return seconds_since(t);
}

// The display's next block of "key: value" lines, up to "---".
inline std::optional<std::vector<std::string>> read_block(PipedProcess& display, double timeout_s) {
  return display.read_until("---", std::chrono::milliseconds(static_cast<int>(timeout_s * 1000)));
}

// The value of "key: value" in a block of lines ("" when absent).
inline std::string field(const std::vector<std::string>& lines, const std::string& key) {
  for (const auto& l : lines)
    if (l.rfind(key + ": ", 0) == 0) return l.substr(key.size() + 2);
  return "";
}

// Runs a shell command and returns its stdout.
inline std::string shell(const std::string& cmd) {
  return raf::test::run_capture(cmd).out;
}

// socat, a foreign client: one datagram to the robot port, the answer back.
inline std::string socat_ask(std::uint16_t port, const std::string& request) {
  return shell("printf '%s' '" + request +
               "' | socat -t 0.4 -T 2 - UDP:127.0.0.1:" + std::to_string(port) + " 2>&1");
}

inline raf::Result<raf::proto::CommandReply> command(const std::string& endpoint,
                                                     const std::string& name,
                                                     const Json& args = Json::object()) {
  static int n = 0;
  raf::proto::CommandRequest r;
  r.seq = static_cast<std::uint64_t>(++n);
  r.stamp_ns = 1;
  r.id = "t" + std::to_string(n);
  r.command = name;
  r.args = args;
  return raf::send_command(endpoint, r, std::chrono::milliseconds(3000));
}

// Waits until `pred` holds or `timeout_s` passes.
inline bool eventually(const std::function<bool()>& pred, double timeout_s) {
  auto start = Clock::now();
  while (seconds_since(start) < timeout_s) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return pred();
}

// Forwards UDP datagrams from `listen_port` to `to_port`, losing a share at random.
class LossyRelay {
 public:
  LossyRelay(std::uint16_t listen_port, std::uint16_t to_port, double loss, unsigned seed)
      : in_(raf::UdpSocket::bind("127.0.0.1", listen_port).value()),
        out_(raf::UdpSocket::bind("127.0.0.1", 0).value()),
        thread_([this, to_port, loss, seed] {
          std::mt19937 rng(seed);
          std::uniform_real_distribution<double> u(0, 1);
          while (!stop_) {
            auto d = in_.receive(std::chrono::milliseconds(50));
            if (!d) continue;
            ++seen_;
            if (u(rng) < loss) continue;
            ++passed_;
            (void)out_.send_to({"127.0.0.1", to_port}, d->data);
          }
        }) {}
  ~LossyRelay() {
    stop_ = true;
    thread_.join();
  }
  int seen() const { return seen_; }
  int passed() const { return passed_; }

 private:
  raf::UdpSocket in_, out_;
  std::atomic<bool> stop_{false};
  std::atomic<int> seen_{0}, passed_{0};
  std::thread thread_;
};

}  // namespace clock_test
