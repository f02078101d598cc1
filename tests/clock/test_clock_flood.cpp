// raf-clock under a bounded flood, as a hostile peer on the venue's network
// would send it: two command clients asking `status` as fast as they can, or
// one address blasting the robots' port. The display broadcast must keep its
// rate (>= 9 Hz of the configured 10) and another robot must keep getting
// its answers (>= 95 %), measured while the flood runs.
#include <gtest/gtest.h>

#include <mutex>
#include <zmq.hpp>

#include "harness.hpp"
#include "raf/proto/command.hpp"

using namespace clock_test;

namespace {

using namespace std::chrono_literals;

constexpr double kFloodSeconds = 3.0;

// Stamps every display datagram that arrives.
class DisplayCounter {
 public:
  explicit DisplayCounter(std::uint16_t port)
      : socket_(raf::UdpSocket::bind("127.0.0.1", port).value()), thread_([this] {
          while (!stop_) {
            if (!socket_.receive(50ms)) continue;
            std::lock_guard<std::mutex> lock(m_);
            stamps_.push_back(Clock::now());
          }
        }) {}
  ~DisplayCounter() {
    stop_ = true;
    thread_.join();
  }
  // Datagrams a second between two instants.
  double rate_hz(Clock::time_point from, Clock::time_point to) {
    std::lock_guard<std::mutex> lock(m_);
    const auto n =
        std::count_if(stamps_.begin(), stamps_.end(), [&](auto t) { return t >= from && t < to; });
    return static_cast<double>(n) / std::chrono::duration<double>(to - from).count();
  }

 private:
  raf::UdpSocket socket_;
  std::mutex m_;
  std::vector<Clock::time_point> stamps_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// A well-behaved robot at `address`: one PING every 50 ms, each answered
// within 250 ms or counted as lost.
struct RobotTally {
  int asked = 0;
  int answered = 0;
};
RobotTally ping_for(const std::string& address, std::uint16_t port, double seconds) {
  auto socket = raf::UdpSocket::bind(address, 0).value();
  RobotTally tally;
  const auto start = Clock::now();
  while (seconds_since(start) < seconds) {
    ++tally.asked;
    EXPECT_TRUE(socket.send_to({"127.0.0.1", port}, "PING"));
    const auto sent = Clock::now();
    while (seconds_since(sent) < 0.25) {
      auto d = socket.receive(10ms);
      if (d && d->data == "PONG") {
        ++tally.answered;
        break;
      }
    }
    std::this_thread::sleep_until(sent + 50ms);
  }
  return tally;
}

// `clients` DEALER sockets that send `status` without waiting for replies,
// for `seconds` or `max_each` requests each (the flood is bounded).
class CommandFlood {
 public:
  CommandFlood(const std::string& endpoint, int clients, double seconds, int max_each) {
    for (int c = 0; c < clients; ++c) {
      threads_.emplace_back([=, this] {
        zmq::context_t ctx(1);
        zmq::socket_t s(ctx, zmq::socket_type::dealer);
        s.set(zmq::sockopt::linger, 0);
        s.connect(endpoint);
        raf::proto::CommandRequest r;
        r.command = "status";
        r.stamp_ns = 1;
        const auto start = Clock::now();
        for (int i = 0; i < max_each && seconds_since(start) < seconds; ++i) {
          r.seq = static_cast<std::uint64_t>(i + 1);
          r.id = "flood" + std::to_string(c) + "-" + std::to_string(i);
          if (s.send(zmq::buffer(raf::proto::encode(r)), zmq::send_flags::dontwait)) ++sent_;
          zmq::message_t reply;
          while (s.recv(reply, zmq::recv_flags::dontwait)) ++replies_;
        }
      });
    }
  }
  ~CommandFlood() { join(); }
  void join() {
    for (auto& t : threads_)
      if (t.joinable()) t.join();
  }
  int sent() const { return sent_; }

 private:
  std::vector<std::thread> threads_;
  std::atomic<int> sent_{0}, replies_{0};
};

// One address sending PINGs at up to `per_second` (bursts every 10 ms), for
// `seconds` or `max` datagrams: a bounded flood, some hundred times what a
// robot sends.
class RobotFlood {
 public:
  RobotFlood(const std::string& address, std::uint16_t port, double seconds, int max,
             int per_second)
      : thread_([=, this] {
          auto s = raf::UdpSocket::bind(address, 0).value();
          const auto start = Clock::now();
          const int burst = std::max(1, per_second / 100);
          auto next = start;
          for (int i = 0; i < max && seconds_since(start) < seconds;) {
            for (int b = 0; b < burst && i < max; ++b, ++i)
              if (s.send_to({"127.0.0.1", port}, "PING")) ++sent_;
            next += 10ms;
            std::this_thread::sleep_until(next);
          }
        }) {}
  ~RobotFlood() { thread_.join(); }
  int sent() const { return sent_; }

 private:
  std::atomic<int> sent_{0};
  std::thread thread_;
};

struct FloodedClock {
  TestRig rig;
  std::unique_ptr<Process> proc;
  DisplayCounter display{rig.display_port};

  explicit FloodedClock(const std::string& name) : rig(name) {
    proc = std::make_unique<Process>(
        std::vector<std::string>{bin("raf-clock"), "--config", rig.config().string()},
        rig.dir / "clock.log");
    EXPECT_TRUE(eventually([&] { return command(rig.cmd_endpoint(), "status").ok(); }, 10))
        << proc->log();
  }
};

}  // namespace

TEST(ClockFlood, TwoCommandFloodersLeaveTheBroadcastAndTheRobotsTheirShare) {
  FloodedClock clock("cmdflood");
  // A run, so that every robot request is answered in full, not with STOP.
  ASSERT_TRUE(command(clock.rig.cmd_endpoint(), "start_trial").ok());
  ASSERT_TRUE(command(clock.rig.cmd_endpoint(), "start_run").ok());

  const auto start = Clock::now();
  CommandFlood flood(clock.rig.cmd_endpoint(), 2, kFloodSeconds, 200000);
  std::this_thread::sleep_for(300ms);  // the flood is under way
  const auto measured_from = Clock::now();
  const auto robot = ping_for("127.0.0.2", clock.rig.robot_port, kFloodSeconds - 0.6);
  const auto measured_to = Clock::now();
  flood.join();
  const double hz = clock.display.rate_hz(measured_from, measured_to);
  std::printf("command flood: %d requests in %.1f s; broadcast %.1f Hz; robot %d/%d answered\n",
              flood.sent(), seconds_since(start), hz, robot.answered, robot.asked);
  EXPECT_GT(flood.sent(), 2000) << "the flood did not flood";
  EXPECT_GE(hz, 9.0);
  EXPECT_GE(robot.answered, 0.95 * robot.asked);
  EXPECT_TRUE(clock.proc->running()) << clock.proc->log();
  // And the operator's own command still gets through afterwards.
  EXPECT_TRUE(eventually([&] { return command(clock.rig.cmd_endpoint(), "status").ok(); }, 5));
}

TEST(ClockFlood, OneAddressFloodingTheRobotPortLeavesTheOtherRobotsAnswered) {
  FloodedClock clock("robotflood");
  ASSERT_TRUE(command(clock.rig.cmd_endpoint(), "start_trial").ok());
  ASSERT_TRUE(command(clock.rig.cmd_endpoint(), "start_run").ok());

  RobotFlood flood("127.0.0.3", clock.rig.robot_port, kFloodSeconds, 2'000'000, 50'000);
  std::this_thread::sleep_for(300ms);
  const auto measured_from = Clock::now();
  const auto robot = ping_for("127.0.0.2", clock.rig.robot_port, kFloodSeconds - 0.6);
  const auto measured_to = Clock::now();
  const double hz = clock.display.rate_hz(measured_from, measured_to);
  std::printf("robot flood: broadcast %.1f Hz; robot %d/%d answered\n", hz, robot.answered,
              robot.asked);
  EXPECT_GE(hz, 9.0);
  EXPECT_GE(robot.answered, 0.95 * robot.asked);
  auto status = command(clock.rig.cmd_endpoint(), "status");
  ASSERT_TRUE(status.ok());
  const auto throttled = status->result["robot"]["throttled"].get<std::uint64_t>();
  std::printf("robot flood: %d datagrams sent, %llu throttled\n", flood.sent(),
              static_cast<unsigned long long>(throttled));
  EXPECT_GT(throttled, 1000u) << "the flooding address was not held to its budget";
}
