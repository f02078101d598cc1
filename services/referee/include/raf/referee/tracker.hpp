// A part's track in the field plane: a constant-velocity Kalman filter on
// (x, y, vx, vy), fed with measurements that each carry their own 2x2
// covariance (one camera's sighting, or several cameras' fused). Between
// measurements it predicts, so a part missed for a few frames keeps moving
// along its velocity. Pure: time comes in with every call.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace raf::referee {

using Vec2d = Eigen::Vector2d;
using Mat2d = Eigen::Matrix2d;

struct TrackerSettings {
  // White-acceleration spectral density (mm^2/s^3): how much the velocity may
  // change between frames. A robot's gripper starts and stops a part in a
  // fraction of a second, a resting part not at all.
  double process_noise_mm2_s3 = 1.5e5;
  // While the part's motion is steady (at rest, or carried at an even
  // speed: no innovation beyond maneuver_sigma for quiet_updates updates)
  // the model's acceleration is nearly none, so that the track averages many
  // frames of every camera instead of following the latest one; the first
  // larger innovation goes back to the manoeuvring model.
  double steady_process_noise_mm2_s3 = 1;
  double maneuver_sigma = 3.7;  // chi-square of 2 dof: one false alarm in 1000 updates
  // Only a part at rest is steady: a carried part's path curves (a robot's
  // arm, a turn), and under the steady model the track would lag it by up
  // to maneuver_sigma of the cameras' modelled noise before noticing.
  double steady_max_speed_mm_s = 20;
  int quiet_updates = 10;
  // A track is started with this velocity uncertainty (mm/s, 1 sigma).
  double initial_speed_sigma_mm_s = 500;
  // An innovation beyond this many sigma (and beyond min_jump_mm) restarts
  // the track at the measurement: the part was carried off faster than the
  // model, or put down elsewhere while unseen.
  double restart_sigma = 6;
  double min_jump_mm = 40;
  // No measurement for longer than this (a few frames of every camera): the
  // part was unseen, and whether it stayed steady is not known. Across such
  // a gap the track predicts with the manoeuvring model, and the steadiness
  // is forgotten, so the measurement that finds the part again is weighed
  // against a covariance as open as the gap allows (instead of a steady
  // track's, which would make it lag a part picked up while hidden).
  double gap_s = 0.1;
};

struct TrackEstimate {
  Vec2d position = Vec2d::Zero();
  Vec2d velocity = Vec2d::Zero();
  Mat2d position_cov = Mat2d::Identity();
  std::int64_t t_ns = 0;  // the time of the estimate
};

class PartTrack {
 public:
  PartTrack(const Vec2d& z, const Mat2d& r, std::int64_t t_ns, const TrackerSettings& settings);

  // Folds in one measurement taken at t_ns. A measurement older than the
  // track (another camera's frame that arrived late) is moved to the track's
  // time along the velocity instead of rewinding the filter. Returns false
  // when the measurement restarted the track.
  bool update(const Vec2d& z, const Mat2d& r, std::int64_t t_ns);
  // The state predicted at t_ns (never before the track's own time).
  TrackEstimate predict(std::int64_t t_ns) const;
  std::int64_t last_update_ns() const { return t_ns_; }
  std::uint64_t updates() const { return updates_; }
  bool steady() const {
    return quiet_ >= settings_.quiet_updates &&
           x_.tail<2>().norm() <= settings_.steady_max_speed_mm_s;
  }

 private:
  using Vec4 = Eigen::Vector4d;
  using Mat4 = Eigen::Matrix4d;
  void start(const Vec2d& z, const Mat2d& r, std::int64_t t_ns);
  void propagate(Vec4& x, Mat4& p, double dt) const;

  TrackerSettings settings_;
  Vec4 x_ = Vec4::Zero();
  Mat4 p_ = Mat4::Identity();
  std::int64_t t_ns_ = 0;
  std::uint64_t updates_ = 0;
  int quiet_ = 0;  // updates in a row with a small innovation
};

}  // namespace raf::referee
