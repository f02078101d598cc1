#include "raf/referee/tracker.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace raf::referee {

namespace {
constexpr double kNsPerS = 1e9;
// How far a steady track's covariance is opened when it manoeuvres: as if
// 0.1 s had passed under the manoeuvring model.
constexpr double kManeuverOpenS = 0.1;
}  // namespace

PartTrack::PartTrack(const Vec2d& z, const Mat2d& r, std::int64_t t_ns,
                     const TrackerSettings& settings, const Vec2d& height_shift)
    : settings_(settings) {
  start(z, r, height_shift, t_ns);
}

// The part is where it was seen less what its unknown height did to the
// sighting (z = p + g h): its position's error carries g h, so it is
// correlated with h's.
void PartTrack::start(const Vec2d& z, const Mat2d& r, const Vec2d& g, std::int64_t t_ns) {
  x_ << z.x(), z.y(), 0, 0, 0;
  p_ = Mat5::Zero();
  const double sh2 = settings_.height_sigma_mm * settings_.height_sigma_mm;
  p_.topLeftCorner<2, 2>() = r + sh2 * g * g.transpose();
  p_.block<2, 1>(0, 4) = -sh2 * g;
  p_.block<1, 2>(4, 0) = -sh2 * g.transpose();
  p_(4, 4) = sh2;
  const double sv = settings_.initial_speed_sigma_mm_s;
  p_(2, 2) = p_(3, 3) = sv * sv;
  t_ns_ = t_ns;
  quiet_ = 0;
  past_.assign(1, {t_ns, x_.segment<2>(2)});
  accel_mm_s2_ = 0;
  reset_still();
  ++updates_;
}

void PartTrack::reset_still() {
  still_info_ = Mat2d::Zero();
  still_weighted_ = Vec2d::Zero();
  still_updates_ = 0;
}

// A sighting that agrees with the still mean (within maneuver_sigma of
// their joint noise) shows the part has not moved, however long no camera
// saw it: it joins the mean. One that does not starts a new still period.
void PartTrack::add_still(const Vec2d& z, const Mat2d& r) {
  if (still_updates_ > 0) {
    const Mat2d cov = still_info_.inverse();
    const Vec2d d = z - cov * still_weighted_;
    const double gate = settings_.maneuver_sigma;
    if (d.dot((cov + r).ldlt().solve(d)) > gate * gate) reset_still();
  }
  const Mat2d w = r.inverse();
  still_info_ += w;
  still_weighted_ += w * z;
  ++still_updates_;
}

// x' = F x, P' = F P F^T + Q for white acceleration over dt (per axis
// Q = q [dt^3/3, dt^2/2; dt^2/2, dt]); the height does not change.
void PartTrack::propagate(Vec5& x, Mat5& p, double dt) const {
  if (dt <= 0) return;
  Mat5 f = Mat5::Identity();
  f(0, 2) = f(1, 3) = dt;
  const bool seen_steady = steady() && dt <= settings_.gap_s;
  const double manoeuvre = accel_mm_s2_ * accel_mm_s2_ * settings_.maneuver_time_s;
  const double q = seen_steady ? settings_.steady_process_noise_mm2_s3
                               : std::max(settings_.process_noise_mm2_s3, manoeuvre);
  Mat5 qm = Mat5::Zero();
  for (int axis = 0; axis < 2; ++axis) {
    qm(axis, axis) = q * dt * dt * dt / 3;
    qm(axis, axis + 2) = qm(axis + 2, axis) = q * dt * dt / 2;
    qm(axis + 2, axis + 2) = q * dt;
  }
  x = f * x;
  p = f * p * f.transpose() + qm;
}

bool PartTrack::update(const Vec2d& z_in, const Mat2d& r, std::int64_t t_ns, const Vec2d& g) {
  Vec2d z = z_in;
  if (t_ns < t_ns_) {
    // Late: carry the measurement forward along the track's velocity.
    z += x_.segment<2>(2) * (static_cast<double>(t_ns_ - t_ns) / kNsPerS);
  } else {
    const double dt = static_cast<double>(t_ns - t_ns_) / kNsPerS;
    propagate(x_, p_, dt);
    if (dt > settings_.gap_s) quiet_ = 0;  // found again: steady only once it shows
    t_ns_ = t_ns;
  }
  // z = H x + noise, H = [I 0 g].
  Eigen::Matrix<double, 2, 5> h = Eigen::Matrix<double, 2, 5>::Zero();
  h.leftCols<2>() = Mat2d::Identity();
  h.col(4) = g;
  const Vec2d innovation = z - h * x_;
  Mat2d s = h * p_ * h.transpose() + r;
  const double d2 = innovation.dot(s.ldlt().solve(innovation));
  const double gate = settings_.restart_sigma;
  if (d2 > gate * gate && innovation.norm() > settings_.min_jump_mm) {
    start(z, r, g, t_ns_);
    return false;
  }
  // As seen, not moved along the track's velocity: at rest that is noise.
  add_still(z_in, r);
  const double maneuver = settings_.maneuver_sigma;
  if (d2 <= maneuver * maneuver) {
    ++quiet_;
  } else {
    // It manoeuvres (a turn, a start, a stop): the prediction was too sure,
    // under either model, so the covariance is opened as the manoeuvring
    // model would over a short while; otherwise the track lags the part for
    // several frames while its gain grows back.
    quiet_ = 0;
    Vec5 unused = x_;
    propagate(unused, p_, kManeuverOpenS);
    s = h * p_ * h.transpose() + r;
  }
  const Eigen::Matrix<double, 5, 2> k = p_ * h.transpose() * s.inverse();
  x_ += k * innovation;
  p_ = (Mat5::Identity() - k * h) * p_;
  p_ = (p_ + p_.transpose()) / 2;  // keeps it symmetric against rounding
  ++updates_;
  measure_acceleration();
  return true;
}

// The change of the estimated velocity across the window: on a curve it
// turns with the part, at rest or on a straight it only wanders with the
// noise. A started track's velocity, found from nothing (0 at its start),
// shows as a large one, which lets the new track follow its first frames.
void PartTrack::measure_acceleration() {
  const auto window = static_cast<std::int64_t>(settings_.accel_window_s * kNsPerS);
  past_.push_back({t_ns_, x_.segment<2>(2)});
  while (past_.size() > 2 && t_ns_ - past_[1].t_ns >= window) past_.pop_front();
  const double span = static_cast<double>(t_ns_ - past_.front().t_ns) / kNsPerS;
  accel_mm_s2_ = span > 0 && span >= settings_.accel_window_s / 2
                     ? (past_.back().v - past_.front().v).norm() / span
                     : 0.0;
}

TrackEstimate PartTrack::predict(std::int64_t t_ns) const {
  Vec5 x = x_;
  Mat5 p = p_;
  propagate(x, p, static_cast<double>(t_ns - t_ns_) / kNsPerS);
  if (still_updates_ >= settings_.quiet_updates) {
    const Mat2d cov = still_info_.inverse();
    return {cov * still_weighted_, Vec2d::Zero(), cov, t_ns};
  }
  if (t_ns < t_ns_) {
    // Before the track's time (a camera's frame that came after another's
    // later one): where the part was then, back along its velocity, as sure
    // as now. The track's own position is that of another instant: a state
    // for the late frame put a part carried at 340 mm/s 1.7 mm off.
    x.head<2>() -= x.segment<2>(2) * (static_cast<double>(t_ns_ - t_ns) / kNsPerS);
  }
  return {x.head<2>(), x.segment<2>(2), p.topLeftCorner<2, 2>(), t_ns};
}

}  // namespace raf::referee
