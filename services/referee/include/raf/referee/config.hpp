// The referee's section of config/services.json ("referee"), parsed strictly
// as the clock's is: every key typed and range-checked, an unknown key an
// error naming it and the file. Flags override it in the main.
#pragma once

#include <string>
#include <vector>

#include "raf/json_file.hpp"
#include "raf/result.hpp"

namespace raf::referee {

struct RefereeConfig {
  std::string detections_connect = "tcp://127.0.0.1:5551";
  std::string clock_connect = "tcp://127.0.0.1:5561";
  std::string pub_bind = "tcp://*:5552";
  std::string cmd_bind = "tcp://*:5553";
  std::string journal = "var/referee.sqlite";
  // The contract is a full state at least once a second; more often than
  // 10 Hz is a flood.
  double state_republish_s = 1.0;
  // A camera frame older than this (in the referee's time) is dropped.
  double max_frame_age_s = 2.0;
  // Several cameras, fused per part (empty: detections_connect alone).
  std::vector<std::string> cameras;
  // Whose track: "auto" (the camera's with one camera, the referee's Kalman
  // with several), "kalman" or "camera".
  std::string tracking = "auto";
  // Optional CurveZMQ files instead of the keys folder (raf/auth.hpp).
  std::string curve_server_key;
  std::string curve_allow;
};

// services.json: the "referee" object (absent: the defaults).
Result<RefereeConfig> parse_referee_config(const Json& services,
                                           const std::string& where = "services.json");

}  // namespace raf::referee
