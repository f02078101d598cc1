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
                     const TrackerSettings& settings)
    : settings_(settings) {
  start(z, r, t_ns);
}

void PartTrack::start(const Vec2d& z, const Mat2d& r, std::int64_t t_ns) {
  x_ << z.x(), z.y(), 0, 0;
  p_ = Mat4::Zero();
  p_.topLeftCorner<2, 2>() = r;
  const double sv = settings_.initial_speed_sigma_mm_s;
  p_(2, 2) = p_(3, 3) = sv * sv;
  t_ns_ = t_ns;
  quiet_ = 0;
  ++updates_;
}

// x' = F x, P' = F P F^T + Q for white acceleration over dt (per axis
// Q = q [dt^3/3, dt^2/2; dt^2/2, dt]).
void PartTrack::propagate(Vec4& x, Mat4& p, double dt) const {
  if (dt <= 0) return;
  Mat4 f = Mat4::Identity();
  f(0, 2) = f(1, 3) = dt;
  const bool seen_steady = steady() && dt <= settings_.gap_s;
  const double q =
      seen_steady ? settings_.steady_process_noise_mm2_s3 : settings_.process_noise_mm2_s3;
  Mat4 qm = Mat4::Zero();
  for (int axis = 0; axis < 2; ++axis) {
    qm(axis, axis) = q * dt * dt * dt / 3;
    qm(axis, axis + 2) = qm(axis + 2, axis) = q * dt * dt / 2;
    qm(axis + 2, axis + 2) = q * dt;
  }
  x = f * x;
  p = f * p * f.transpose() + qm;
}

bool PartTrack::update(const Vec2d& z_in, const Mat2d& r, std::int64_t t_ns) {
  Vec2d z = z_in;
  if (t_ns < t_ns_) {
    // Late: carry the measurement forward along the track's velocity.
    z += x_.tail<2>() * (static_cast<double>(t_ns_ - t_ns) / kNsPerS);
  } else {
    const double dt = static_cast<double>(t_ns - t_ns_) / kNsPerS;
    propagate(x_, p_, dt);
    if (dt > settings_.gap_s) quiet_ = 0;  // found again: steady only once it shows
    t_ns_ = t_ns;
  }
  const Vec2d innovation = z - x_.head<2>();
  Mat2d s = p_.topLeftCorner<2, 2>() + r;
  const double d2 = innovation.dot(s.ldlt().solve(innovation));
  const double gate = settings_.restart_sigma;
  if (d2 > gate * gate && innovation.norm() > settings_.min_jump_mm) {
    start(z, r, t_ns_);
    return false;
  }
  const double maneuver = settings_.maneuver_sigma;
  if (d2 <= maneuver * maneuver) {
    ++quiet_;
  } else {
    // It manoeuvres (a turn, a start, a stop): the prediction was too sure,
    // under either model, so the covariance is opened as the manoeuvring
    // model would over a short while; otherwise the track lags the part for
    // several frames while its gain grows back.
    quiet_ = 0;
    Vec4 unused = x_;
    propagate(unused, p_, kManeuverOpenS);
    s = p_.topLeftCorner<2, 2>() + r;
  }
  // K = P H^T S^-1 with H = [I 0].
  const Eigen::Matrix<double, 4, 2> k = p_.leftCols<2>() * s.inverse();
  x_ += k * innovation;
  p_ = (Mat4::Identity() - k * Eigen::Matrix<double, 2, 4>::Identity()) * p_;
  p_ = (p_ + p_.transpose()) / 2;  // keeps it symmetric against rounding
  ++updates_;
  return true;
}

TrackEstimate PartTrack::predict(std::int64_t t_ns) const {
  Vec4 x = x_;
  Mat4 p = p_;
  const std::int64_t t = std::max(t_ns, t_ns_);
  propagate(x, p, static_cast<double>(t - t_ns_) / kNsPerS);
  return {x.head<2>(), x.tail<2>(), p.topLeftCorner<2, 2>(), t};
}

}  // namespace raf::referee
