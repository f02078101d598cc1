// The raf-referee service: sockets around the rules engine. One thread owns
// the state; each input becomes a Change, is applied, journalled, and only
// then published. A library: the main builds it and runs it, tests drive it
// in-process (inproc:// endpoints, a ManualTime) one loop turn at a time.
#pragma once

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "raf/command_server.hpp"
#include "raf/referee/engine.hpp"
#include "raf/referee/fusion.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/stamp_mapper.hpp"
#include "raf/teams.hpp"
#include "raf/time_source.hpp"
#include "raf/zmq_util.hpp"

namespace raf::referee {

struct ServiceOptions {
  std::string detections_connect = "tcp://127.0.0.1:5551";
  // Several cameras: every endpoint listed (detections_connect alone when empty).
  std::vector<std::string> cameras_connect;
  // The parts' track: "auto" is the camera's own smoothing for one camera and
  // the referee's fused Kalman track (fusion.hpp) for several; "kalman" or
  // "camera" (the cameras' own, fused) choose.
  std::string tracking = "auto";
  FusionSettings fusion;
  std::string clock_connect = "tcp://127.0.0.1:5561";
  std::string pub_bind = "tcp://*:5552";
  std::string cmd_bind = "tcp://*:5553";
  std::filesystem::path journal = "var/referee.sqlite";
  bool new_journal = false;  // an empty or foreign journal file is moved aside, not refused
  JournalSync journal_sync = JournalSync::ScoreChanges;  // journal.hpp: what waits for the disk
  double state_republish_s = 1.0;
  StampMapperSettings frame_time;  // how cameras' stamps are mapped into the referee's time
  ZmqSettings zmq;
  std::optional<CurveServerOptions> curve;
  Teams teams;  // the event's teams: the standings name them
};

class RefereeService {
 public:
  // Opens the journal (resuming from it) and the sockets, and publishes the
  // state once. The error says which and why.
  static Result<std::unique_ptr<RefereeService>> open(const ServiceOptions& options,
                                                      const Field& field, const Rules& rules,
                                                      zmq::context_t& zmq_context,
                                                      const TimeSource& time = system_time());
  ~RefereeService();
  RefereeService(const RefereeService&) = delete;
  RefereeService& operator=(const RefereeService&) = delete;

  // One turn of the loop: serves what arrives within `timeout` (returning as
  // soon as something was served), ends machine delays that are due and
  // republishes the state when it is time.
  void poll_once(std::chrono::milliseconds timeout);
  // Turns the loop until shutdown_requested(); the process exit code.
  int run();
  const State& state() const;

 private:
  class Impl;
  explicit RefereeService(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The main's whole service: its own ZeroMQ context and the system's time.
int run_service(const ServiceOptions& options, const Field& field, const Rules& rules);

}  // namespace raf::referee
