// Per-part smoothing of the measured positions.
//
// "iir" is the paper's first-order filter: a measurement closer than the low
// bound to the estimate moves it with weight alpha_stationary (0.15), one up
// to the high bound with alpha_moving (0.70), one beyond is discarded as
// invalid. A part that really jumped (picked up and put down elsewhere)
// would then stay invalid forever, so after `reacquire_after` consecutive
// invalid measurements that agree with each other the track restarts there.
// "kalman" is a constant-velocity Kalman filter per axis with the same gate.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "raf/json_file.hpp"
#include "raf/result.hpp"

namespace raf::camera {

struct SmoothingSettings {
  std::string method = "iir";  // "iir", "kalman" or "none"
  double low_bound_mm = 15;
  double high_bound_mm = 150;
  double alpha_stationary = 0.15;
  double alpha_moving = 0.70;
  double process_noise_mm_s2 = 2000;
  double measurement_noise_mm = 2;
  int reacquire_after = 3;
  double forget_after_s = 2.0;  // a part unseen this long starts again as "new"

  // From services.json camera.smoothing; missing keys keep the defaults.
  static Result<SmoothingSettings> from_json(const Json& j);
};

// camera.smoothing, strictly (unknown keys refused); throws KeyError.
SmoothingSettings read_smoothing(const JsonReader& r);

struct Smoothed {
  double x = 0, y = 0, yaw_deg = 0;
  std::string state;  // "new", "stationary", "moving", "invalid", "raw"
};

class PartSmoother {
 public:
  explicit PartSmoother(SmoothingSettings settings) : settings_(std::move(settings)) {}
  Smoothed update(int id, double x, double y, double yaw_deg, std::int64_t t_ns);
  void reset() { tracks_.clear(); }

 private:
  struct Track {
    double x = 0, y = 0, yaw = 0;
    double vx = 0, vy = 0;
    double pxx[2][2]{}, pyy[2][2]{};  // Kalman covariances per axis (position, velocity)
    std::int64_t t_ns = 0;
    int invalid_run = 0;
    double last_invalid_x = 0, last_invalid_y = 0;
  };
  Smoothed start(Track& t, double x, double y, double yaw, std::int64_t t_ns) const;
  Smoothed update_iir(Track& t, double x, double y, double yaw) const;
  Smoothed update_kalman(Track& t, double x, double y, double yaw, double dt) const;
  bool reject(Track& t, double x, double y, double distance, Smoothed& out) const;

  SmoothingSettings settings_;
  std::map<int, Track> tracks_;
};

}  // namespace raf::camera
