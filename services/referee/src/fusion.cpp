#include "raf/referee/fusion.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>

namespace raf::referee {

namespace {

constexpr double kNsPerS = 1e9;

std::int64_t to_ns(double seconds) {
  return static_cast<std::int64_t>(seconds * kNsPerS);
}

// The mean side of a marker's quadrilateral, in pixels (0 when degenerate).
double side_px(const std::array<std::array<double, 2>, 4>& c) {
  double sum = 0;
  for (int i = 0; i < 4; ++i) {
    const auto& a = c[static_cast<std::size_t>(i)];
    const auto& b = c[static_cast<std::size_t>((i + 1) % 4)];
    sum += std::hypot(a[0] - b[0], a[1] - b[1]);
  }
  return sum / 4;
}

// Far beyond any field (the schema bounds nothing): such a number from a
// socket would poison a track for good, so the sighting is left out.
constexpr double kMaxFieldMm = 1e5;
bool plausible_mm(double v) {
  return std::isfinite(v) && std::abs(v) <= kMaxFieldMm;
}

std::string mm_text(double mm) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.0f mm", mm);
  return buf;
}

}  // namespace

std::optional<Tracking> tracking_from_string(const std::string& name) {
  if (name == "kalman") return Tracking::Kalman;
  if (name == "camera") return Tracking::Camera;
  return std::nullopt;
}

const char* to_string(Tracking tracking) {
  return tracking == Tracking::Kalman ? "kalman" : "camera";
}

double centre_sigma_px(const PoseFit& fit, const FusionSettings& s) {
  if (!fit.reprojection_error_px) return s.pixel_sigma_px;
  // The RMS is of each corner's 2-D residual: per axis 1/sqrt(2) of it. A
  // frame that does not say how many markers it used had at least the 4
  // a pose needs.
  constexpr int kMinMarkers = 4, kPoseParameters = 6;
  const double corners = 4.0 * std::max(fit.markers_used, kMinMarkers);
  const double residuals = 2 * corners;
  const double corner = std::max(*fit.reprojection_error_px / std::sqrt(2.0) *
                                     std::sqrt(residuals / (residuals - kPoseParameters)),
                                 s.min_corner_sigma_px);
  const double centre2 = corner * corner / 4;
  const double pose2 = corner * corner * kPoseParameters / residuals;
  return std::sqrt(centre2 + pose2);
}

// Across the line of sight a pixel spans mm_per_px; along it (on the floor
// plane, seen at angle theta from the vertical) 1/cos(theta) more.
Mat2d sighting_cov(const std::optional<Eigen::Vector3d>& camera_mm, const Eigen::Vector3d& part_mm,
                   double mm_per_px, const PoseFit& fit, const FusionSettings& s) {
  const double across = std::max(mm_per_px * centre_sigma_px(fit, s), 1e-3);
  if (!camera_mm) return Mat2d::Identity() * across * across;
  const Vec2d ground = part_mm.head<2>() - camera_mm->head<2>();
  const double height = std::max(camera_mm->z() - part_mm.z(), 1.0);
  const double tan_theta = ground.norm() / height;
  const double along2 = across * across * (1 + tan_theta * tan_theta);
  const Vec2d u = ground.norm() > 1e-6 ? Vec2d(ground.normalized()) : Vec2d(1, 0);
  const Vec2d v(-u.y(), u.x());
  return along2 * u * u.transpose() + across * across * v * v.transpose();
}

Vec2d height_shift(const Eigen::Vector3d& camera_mm, const Eigen::Vector3d& part_mm) {
  const double height = std::max(camera_mm.z() - part_mm.z(), 1.0);
  return (part_mm.head<2>() - camera_mm.head<2>()) / height;
}

CameraFrame camera_frame(const proto::Detections& d, std::int64_t t_ns, const FusionSettings& s) {
  CameraFrame f;
  f.camera_id = d.camera_id;
  f.t_ns = t_ns;
  f.frame = d.frame;
  if (d.camera_pose) {
    f.reprojection_error_px = d.camera_pose->reprojection_error_px;
    const auto& c = d.camera_pose->position_mm;
    if (plausible_mm(c[0]) && plausible_mm(c[1]) && plausible_mm(c[2])) {
      f.camera_position_mm = Eigen::Vector3d(c[0], c[1], c[2]);
    }
    if (!std::isfinite(*f.reprojection_error_px) || *f.reprojection_error_px < 0) {
      f.reprojection_error_px.reset();
    }
    f.markers_used = std::max(d.camera_pose->markers_used, 0);
  }
  std::map<int, double> marker_side;
  for (const auto& m : d.markers) {
    if (m.kind == "part") marker_side[m.id] = side_px(m.corners_px);
  }
  const bool raw = s.tracking == Tracking::Kalman;
  for (const auto& p : d.parts) {
    if (p.smoothing == "invalid") continue;
    Sighting sighting;
    sighting.part_id = p.id;
    const double x = raw && p.raw_x_mm ? *p.raw_x_mm : p.x_mm;
    const double y = raw && p.raw_y_mm ? *p.raw_y_mm : p.y_mm;
    if (!plausible_mm(x) || !plausible_mm(y) || !plausible_mm(p.z_mm)) continue;
    sighting.position = Vec2d(x, y);
    const auto side = marker_side.find(p.id);
    const double mm_per_px =
        side != marker_side.end() && side->second > 1 && std::isfinite(side->second)
            ? s.part_marker_mm / side->second
            : s.mm_per_px_unknown;
    sighting.cov = sighting_cov(f.camera_position_mm, Eigen::Vector3d(x, y, p.z_mm), mm_per_px,
                                PoseFit{f.reprojection_error_px, f.markers_used}, s);
    if (f.camera_position_mm) {
      sighting.height_shift = height_shift(*f.camera_position_mm, Eigen::Vector3d(x, y, p.z_mm));
    }
    f.parts.push_back(sighting);
  }
  return f;
}

// The information-weighted mean of the used cameras' latest sightings of a
// part within the window of t_ns (moved to t_ns along the track's velocity).
std::optional<Sighting> Fusion::fused_sightings(int part_id, const std::string& except,
                                                std::int64_t t_ns,
                                                std::vector<std::string>* who) const {
  const auto window = to_ns(settings_.window_s);
  const auto track = tracks_.find(part_id);
  Mat2d info = Mat2d::Zero();
  Vec2d weighted = Vec2d::Zero();
  for (const auto& [id, cam] : cameras_) {
    if (id == except || cam.status.set_aside) continue;
    const auto it = cam.latest.find(part_id);
    if (it == cam.latest.end() || std::llabs(t_ns - it->second.t_ns) > window) continue;
    Vec2d p = it->second.sighting.position;
    Mat2d cov = it->second.sighting.cov;
    const double age_s = static_cast<double>(t_ns - it->second.t_ns) / kNsPerS;
    if (track != tracks_.end()) {
      p += track->second.predict(t_ns).velocity * age_s;
    } else {
      // No track to move it along (the cameras' own tracking): its own
      // camera's last two sightings tell whether the part moves. If they
      // clearly show it, it is moved along them; if not, it stays (moved by
      // their noise it would be worse off), only as uncertain as that
      // move. Either way as uncertain as the velocity.
      const Vec2d moved = it->second.velocity * age_s;
      const Mat2d moved_cov = it->second.velocity_cov * age_s * age_s;
      const bool moving = moved.squaredNorm() > 0 &&
                          moved.dot(moved_cov.ldlt().solve(moved)) >
                              settings_.tracker.maneuver_sigma * settings_.tracker.maneuver_sigma;
      if (moving) p += moved;
      cov += moved_cov + (moving ? Mat2d::Zero() : Mat2d(moved * moved.transpose()));
    }
    const Mat2d w = cov.inverse();
    info += w;
    weighted += w * p;
    if (who) who->push_back(id);
  }
  if (info.determinant() <= 0) return std::nullopt;
  Sighting out;
  out.part_id = part_id;
  out.cov = info.inverse();
  out.position = out.cov * weighted;
  return out;
}

// What a camera's sighting is checked against: the other cameras' sightings
// in the window and, with the referee's tracking, the part's predicted track.
std::optional<Fusion::Reference> Fusion::reference(int part_id, const std::string& except,
                                                   std::int64_t t_ns) const {
  auto others = fused_sightings(part_id, except, t_ns, nullptr);
  std::optional<Sighting> track;
  const auto it = tracks_.find(part_id);
  if (it != tracks_.end() && t_ns - it->second.last_update_ns() <= to_ns(settings_.keep_unseen_s)) {
    const auto e = it->second.predict(t_ns);
    track = Sighting{part_id, e.position, e.position_cov};
  }
  if (!others && !track) return std::nullopt;
  if (!others) return Reference{*track, false};
  if (!track) return Reference{*others, true};
  // Both: their information-weighted mean.
  const Mat2d wa = others->cov.inverse(), wb = track->cov.inverse();
  Sighting both;
  both.part_id = part_id;
  both.cov = (wa + wb).inverse();
  both.position = both.cov * (wa * others->position + wb * track->position);
  return Reference{both, true};
}

Fusion::Verdict Fusion::judge(const CameraFrame& frame) const {
  Verdict v;
  v.rejected.assign(frame.parts.size(), false);
  for (std::size_t i = 0; i < frame.parts.size(); ++i) {
    const auto& s = frame.parts[i];
    const auto ref = reference(s.part_id, frame.camera_id, frame.t_ns);
    if (!ref) continue;
    const Vec2d d = s.position - ref->fused.position;
    const Mat2d cov = s.cov + ref->fused.cov;
    const double gate = settings_.gate_sigma;
    const auto track = tracks_.find(s.part_id);
    const double speed =
        track != tracks_.end() ? track->second.predict(frame.t_ns).velocity.norm() : 0.0;
    const double tolerance = settings_.min_disagree_mm + speed * settings_.time_uncertainty_s;
    const bool off = d.dot(cov.ldlt().solve(d)) > gate * gate && d.norm() > tolerance;
    ++v.compared;
    v.disagree += off ? 1 : 0;
    if (ref->from_cameras) {
      ++v.compared_cameras;
      v.disagree_cameras += off ? 1 : 0;
      // Against a track alone a sighting far off means the part moved
      // unseen: the track restarts there. Against another camera it is
      // one of the two that is wrong, and this one is the newcomer.
      v.rejected[i] = off;
    }
  }
  return v;
}

void Fusion::update_health(Camera& cam, const CameraFrame& frame, const Verdict& v,
                           std::optional<double> jump_mm, std::vector<std::string>& log) {
  auto& st = cam.status;
  // Judged only against the other cameras: a part moved while no camera saw
  // it disagrees with its track, not with anyone.
  const bool disagrees = v.disagree_cameras >= 1 && 2 * v.disagree_cameras >= v.compared_cameras;
  if (!st.set_aside && (jump_mm || disagrees)) {
    st.set_aside = true;
    ++st.times_set_aside;
    cam.agree_streak = 0;
    st.reason = jump_mm ? "its pose jumped " + mm_text(*jump_mm)
                        : "disagrees with the others on " + std::to_string(v.disagree_cameras) +
                              " of " + std::to_string(v.compared_cameras) + " parts";
    log.push_back("camera " + frame.camera_id + " set aside at frame " +
                  std::to_string(frame.frame) + ": " + st.reason);
    return;
  }
  if (!st.set_aside) return;
  if (jump_mm || v.disagree > 0) {
    cam.agree_streak = 0;
  } else if (v.compared > 0) {
    ++cam.agree_streak;
  }
  if (cam.agree_streak >= settings_.agree_frames_to_return) {
    st.set_aside = false;
    log.push_back("camera " + frame.camera_id + " taken back at frame " +
                  std::to_string(frame.frame) + " (agrees again; was: " + st.reason + ")");
    st.reason.clear();
    cam.latest.clear();
  }
}

void Fusion::use(Camera& cam, const CameraFrame& frame, const Verdict& v) {
  const auto keep = to_ns(settings_.keep_unseen_s);
  for (std::size_t i = 0; i < frame.parts.size(); ++i) {
    if (v.rejected[i]) continue;
    const auto& s = frame.parts[i];
    Stamped stamped{s, frame.t_ns};
    const auto before = cam.latest.find(s.part_id);
    if (before != cam.latest.end() && frame.t_ns > before->second.t_ns &&
        frame.t_ns - before->second.t_ns <= keep) {
      const double dt = static_cast<double>(frame.t_ns - before->second.t_ns) / kNsPerS;
      stamped.velocity = (s.position - before->second.sighting.position) / dt;
      stamped.velocity_cov = (s.cov + before->second.sighting.cov) / (dt * dt);
    }
    cam.latest[s.part_id] = stamped;
    auto& seen = last_seen_ns_[s.part_id];
    seen = std::max(seen, frame.t_ns);
    if (settings_.tracking != Tracking::Kalman) continue;
    auto it = tracks_.find(s.part_id);
    if (it == tracks_.end() || frame.t_ns - it->second.last_update_ns() > keep) {
      tracks_.insert_or_assign(
          s.part_id, PartTrack(s.position, s.cov, frame.t_ns, settings_.tracker, s.height_shift));
    } else {
      it->second.update(s.position, s.cov, frame.t_ns, s.height_shift);
    }
  }
}

Fusion::Added Fusion::add(const CameraFrame& frame) {
  Added out;
  auto [it, created] = cameras_.try_emplace(frame.camera_id);
  Camera& cam = it->second;
  if (created) cam.status.camera_id = frame.camera_id;
  cam.last_frame_ns = std::max(cam.last_frame_ns, frame.t_ns);
  std::optional<double> jump_mm;
  if (frame.camera_position_mm) {
    if (cam.last_position_mm) {
      const double moved = (*frame.camera_position_mm - *cam.last_position_mm).norm();
      if (moved > settings_.pose_jump_mm) jump_mm = moved;
    }
    cam.last_position_mm = frame.camera_position_mm;
  }
  const auto verdict = judge(frame);
  update_health(cam, frame, verdict, jump_mm, out.log);
  if (cam.status.set_aside) {
    ++cam.status.frames_set_aside;
    return out;
  }
  ++cam.status.frames_used;
  latest_ns_ = std::max(latest_ns_, frame.t_ns);
  use(cam, frame, verdict);
  out.frame = engine_frame(frame);
  return out;
}

std::optional<FusedPart> Fusion::part(int id, std::int64_t t_ns) const {
  const auto seen = last_seen_ns_.find(id);
  if (seen == last_seen_ns_.end() || t_ns - seen->second > to_ns(settings_.keep_unseen_s)) {
    return std::nullopt;
  }
  FusedPart out;
  out.id = id;
  out.last_seen_ns = seen->second;
  auto fused = fused_sightings(id, "", t_ns, &out.cameras);
  if (settings_.tracking == Tracking::Kalman) {
    const auto track = tracks_.find(id);
    if (track == tracks_.end()) return std::nullopt;
    out.estimate = track->second.predict(t_ns);
    return out;
  }
  if (!fused) {
    // No camera saw it within the window: the last fused position stands.
    fused = fused_sightings(id, "", seen->second, &out.cameras);
    if (!fused) return std::nullopt;
  }
  out.estimate.position = fused->position;
  out.estimate.position_cov = fused->cov;
  out.estimate.t_ns = t_ns;
  return out;
}

// Every part a camera saw recently, at the frame's time.
DetectionsFrame Fusion::engine_frame(const CameraFrame& frame) const {
  DetectionsFrame out;
  out.t_ns = frame.t_ns;
  out.camera_id = frame.camera_id;
  out.frame = frame.frame;
  out.reprojection_error_px = frame.reprojection_error_px;
  for (const auto& [id, seen] : last_seen_ns_) {
    (void)seen;
    if (auto p = part(id, frame.t_ns)) {
      out.parts.push_back({id, p->estimate.position.x(), p->estimate.position.y()});
    }
  }
  return out;
}

std::vector<CameraFusionStatus> Fusion::cameras(std::int64_t now_ns) const {
  std::vector<CameraFusionStatus> out;
  for (const auto& [id, cam] : cameras_) {
    auto st = cam.status;
    st.silent = now_ns - cam.last_frame_ns > to_ns(settings_.silent_after_s);
    out.push_back(std::move(st));
  }
  return out;
}

}  // namespace raf::referee
