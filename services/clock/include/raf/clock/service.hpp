// raf-clock as a library (its main only parses flags): one thread owns the clock state and polls
// the command socket, the referee's state, and the robots' UDP socket; it journals every change
// before publishing it, and broadcasts the display datagram.
#pragma once

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <zmq.hpp>

#include "raf/auth.hpp"
#include "raf/clock/clock.hpp"
#include "raf/clock/config.hpp"
#include "raf/clock/journal.hpp"
#include "raf/clock/robot_protocol.hpp"
#include "raf/command_server.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/referee.hpp"
#include "raf/source_budget.hpp"
#include "raf/time_source.hpp"
#include "raf/udp.hpp"
#include "raf/zmq_util.hpp"

namespace raf::clock {

struct ServiceOptions {
  std::filesystem::path config_dir;
  std::optional<std::uint64_t> seed;  // --seed: overrides services.json clock.draw_seed
  std::string fixed_draw;             // --fixed-draw: the same types every run (rehearsals)
  std::string journal;                // --journal: overrides clock.journal
  bool insecure = false;              // --insecure: commands open, datagrams unsigned
  // Where the service's time comes from (tests give a ManualTime).
  const TimeSource* time = &system_time();
};

struct Counters {
  std::uint64_t robot_requests = 0;
  std::uint64_t robot_errors = 0;     // unknown, empty or oversized requests
  std::uint64_t robot_throttled = 0;  // over one address's budget: not answered
  std::uint64_t datagrams_sent = 0;
  std::uint64_t datagram_send_errors = 0;
  std::uint64_t referee_states = 0;
  std::uint64_t referee_bad_messages = 0;
};

class ClockService {
 public:
  static Result<std::unique_ptr<ClockService>> create(const ServiceOptions& options);
  // Only the configuration (rules.json, services.json, field.json): an error
  // names the file and key; the main exits 2 on it.
  static Status check_config(const ServiceOptions& options);
  // Runs until shutdown_requested(); the exit code. Tells systemd it is
  // ready, feeds its watchdog and says when it stops.
  int run();
  // One turn of the loop: the clock's tick, at most one poll of the sockets
  // (waiting up to `max_wait`), the display broadcast and the run tick when
  // due. run() is this in a loop; tests drive it in-process, turn by turn,
  // with a ManualTime, so they wait on outcomes and never on wall time.
  void step(std::chrono::milliseconds max_wait = std::chrono::milliseconds(100));
  // Where the command socket is bound (its port, when the config said 0).
  std::string command_endpoint() const;
  const Counters& counters() const { return counters_; }

 private:
  struct Parsed {
    ClockConfig rules;
    ServiceConfig service;
    SlotLayout layout;
    ZmqSettings zmq;
  };
  static Result<Parsed> parse_config(const ServiceOptions& options);
  ClockService(ClockConfig rules, ServiceConfig service, SlotLayout layout,
               const ServiceOptions& options);
  Status open_sockets();
  Status resume_from_journal();

  void poll_once(std::chrono::milliseconds max_wait);
  void read_referee();
  void read_robots();
  proto::CommandReply handle_command(const proto::CommandRequest& request);
  std::optional<std::string> apply_change(const Change& change);
  void publish_event(const ClockEvent& event);
  void publish_tick();
  void broadcast_if_due();
  void broadcast(const proto::ClockState& display);
  RobotView robot_view(std::int64_t now) const;
  Json status_json(std::int64_t now) const;
  TimeAnchor anchor_now() const;

  Clock clock_;
  ServiceConfig service_;
  SlotLayout layout_;
  ServiceOptions options_;
  const TimeSource& time_;
  std::string boot_id_;

  ClockState state_;
  std::optional<proto::RefereeState> referee_;
  std::int64_t referee_seen_mono_ = 0;
  std::optional<Journal> journal_;

  zmq::context_t ctx_;
  ZmqSettings zmq_;
  std::unique_ptr<CommandServer> commands_;
  std::optional<zmq::socket_t> pub_;
  std::optional<zmq::socket_t> referee_sub_;
  std::optional<UdpSocket> robot_udp_;
  std::optional<UdpSocket> display_udp_;
  std::optional<SigningKey> display_key_;  // nullopt: insecure, datagrams unsigned

  std::uint64_t run_seq_ = 0;
  std::uint64_t display_seq_ = 0;
  std::string last_display_key_;
  std::int64_t next_broadcast_mono_ = 0;
  std::int64_t next_tick_mono_ = 0;
  Counters counters_;
  // 50 requests a second per robot address on average, 100 at once: several
  // times what a robot's controller needs, a small share of the loop.
  SourceBudget robot_budget_{50, 100};
  bool send_error_logged_ = false;
};

}  // namespace raf::clock
