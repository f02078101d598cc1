// A part's track in the field plane: a constant-velocity Kalman filter on
// (x, y, vx, vy) and the part's height above its nominal one (h), fed with
// measurements that each carry their own 2x2 covariance and how far a mm of
// height shifts them on the floor (a camera places the part at its nominal
// height: one seeing it at angle theta from the vertical, from the
// direction u, puts it h tan(theta) u further off). The height's error is
// one per part, shared by every camera that sees it, so it is estimated
// with the part, not added to each sighting's noise: as independent noise
// it made two cameras whose lines of sight cross at a shallow angle
// triangulate, their small errors across the line magnified along it (in
// test_fusion: 0.31 mm fused against 0.14 mm for the better camera, RMS
// over 40 runs of cameras erring by a fixed offset each). Cameras on
// opposite sides see h move them opposite ways, which measures it. Between
// measurements it predicts, so a part missed for a few frames keeps moving
// along its velocity. Pure: time comes in with every call.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>

namespace raf::referee {

using Vec2d = Eigen::Vector2d;
using Mat2d = Eigen::Matrix2d;

struct TrackerSettings {
  // White-acceleration spectral density (mm^2/s^3): how much the velocity may
  // change between frames. A robot's gripper starts and stops a part in a
  // fraction of a second, a resting part not at all.
  double process_noise_mm2_s3 = 1.5e5;
  // A turn's acceleration is not white: it lasts. As Singer's model puts it,
  // an acceleration of spread a that stays for about maneuver_time_s is
  // followed by a white-acceleration model of density a^2 maneuver_time_s
  // (per axis 2 (a^2/2) tau). The track measures a as the change of its
  // velocity over accel_window_s and, while that is the larger, models the
  // manoeuvre with it: round a tight curve at 1 m/s (3.3 m/s^2) the fixed
  // density above lagged the part 2.4 times the cameras' error.
  double maneuver_time_s = 0.5;
  double accel_window_s = 0.2;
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
  // The part's height is known to within this (mm, 1 sigma): the prior of h.
  double height_sigma_mm = 3;
};

struct TrackEstimate {
  Vec2d position = Vec2d::Zero();
  Vec2d velocity = Vec2d::Zero();
  Mat2d position_cov = Mat2d::Identity();
  std::int64_t t_ns = 0;  // the time of the estimate
};

class PartTrack {
 public:
  PartTrack(const Vec2d& z, const Mat2d& r, std::int64_t t_ns, const TrackerSettings& settings,
            const Vec2d& height_shift = Vec2d::Zero());

  // Folds in one measurement taken at t_ns. A measurement older than the
  // track (another camera's frame that arrived late) is moved to the track's
  // time along the velocity instead of rewinding the filter. Returns false
  // when the measurement restarted the track.
  // height_shift: the mm on the floor per mm of the part's height error.
  bool update(const Vec2d& z, const Mat2d& r, std::int64_t t_ns,
              const Vec2d& height_shift = Vec2d::Zero());
  // The state predicted at t_ns (before the track's own time, a late
  // frame's, moved back along the track's velocity); at rest
  // (steady and slow since quiet_updates) the information-weighted mean of
  // every sighting since it came to rest, at zero velocity.
  TrackEstimate predict(std::int64_t t_ns) const;
  std::int64_t last_update_ns() const { return t_ns_; }
  std::uint64_t updates() const { return updates_; }
  // The acceleration the track measured over its last accel_window_s.
  double acceleration_mm_s2() const { return accel_mm_s2_; }
  bool steady() const {
    return quiet_ >= settings_.quiet_updates &&
           x_.segment<2>(2).norm() <= settings_.steady_max_speed_mm_s;
  }

 private:
  using Vec5 = Eigen::Matrix<double, 5, 1>;
  using Mat5 = Eigen::Matrix<double, 5, 5>;
  void start(const Vec2d& z, const Mat2d& r, const Vec2d& height_shift, std::int64_t t_ns);
  void propagate(Vec5& x, Mat5& p, double dt) const;
  void measure_acceleration();

  TrackerSettings settings_;
  Vec5 x_ = Vec5::Zero();  // x, y, vx, vy, h
  Mat5 p_ = Mat5::Identity();
  std::int64_t t_ns_ = 0;
  std::uint64_t updates_ = 0;
  int quiet_ = 0;  // updates in a row with a small innovation
  // The velocity at recent updates (oldest first, within accel_window_s)
  // and the acceleration they show (mm/s^2).
  struct PastVelocity {
    std::int64_t t_ns;
    Vec2d v;
  };
  std::deque<PastVelocity> past_;
  double accel_mm_s2_ = 0;
  // Every camera's sightings since the part came to rest (quiet updates
  // while the track is slow), as an information sum: at rest the part's
  // position is their information-weighted mean. The constant-velocity
  // filter, even with its steady model's small process noise, weighs mostly
  // the last few sightings (its velocity wanders with them), so at rest its
  // estimate followed one camera's latest frames.
  void reset_still();
  void add_still(const Vec2d& z, const Mat2d& r);
  Mat2d still_info_ = Mat2d::Zero();
  Vec2d still_weighted_ = Vec2d::Zero();
  int still_updates_ = 0;
};

}  // namespace raf::referee
