// The raf-referee service: sockets around the rules engine. One thread owns
// the state; each input becomes a Change, is applied, journalled, and only
// then published.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "raf/command_server.hpp"
#include "raf/referee/engine.hpp"
#include "raf/referee/stamp_mapper.hpp"
#include "raf/zmq_util.hpp"

namespace raf::referee {

struct ServiceOptions {
  std::string detections_connect = "tcp://127.0.0.1:5551";
  std::string clock_connect = "tcp://127.0.0.1:5561";
  std::string pub_bind = "tcp://*:5552";
  std::string cmd_bind = "tcp://*:5553";
  std::filesystem::path journal = "var/referee.sqlite";
  bool new_journal = false;  // an empty or foreign journal file is moved aside, not refused
  double state_republish_s = 1.0;
  StampMapperSettings frame_time;  // how cameras' stamps are mapped into the referee's time
  ZmqSettings zmq;
  std::optional<CurveServerOptions> curve;
};

// Runs until raf::shutdown_requested(); returns the process exit code.
int run_service(const ServiceOptions& options, const Field& field, const Rules& rules);

}  // namespace raf::referee
