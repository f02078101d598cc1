#include "raf/referee/camera_clocks.hpp"

#include <cstdio>

#include "raf/referee/replay.hpp"

namespace raf::referee {

namespace {

std::string signed_seconds(std::int64_t ns) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%+.3f s", static_cast<double>(ns) / 1e9);
  return buf;
}

std::optional<std::string> warning_of(const StampStats& s) {
  std::string w;
  if (s.jumps > 0 && s.last_jump_ns) {
    w = "clock stepped by " + signed_seconds(*s.last_jump_ns) + " (" + std::to_string(s.jumps) +
        (s.jumps == 1 ? " step" : " steps") + ", offset re-anchored)";
  }
  const auto dropped = s.dropped_future + s.dropped_stale;
  if (dropped > 0) {
    if (!w.empty()) w += "; ";
    w += std::to_string(dropped) + " frames dropped (" + std::to_string(s.dropped_future) +
         " stamped in the future, " + std::to_string(s.dropped_stale) + " too old)";
  }
  if (w.empty()) return std::nullopt;
  return w;
}

}  // namespace

CameraClocks::Admitted CameraClocks::admit(const proto::Detections& d, std::int64_t recv_ns) {
  Admitted out;
  auto it = cameras_.find(d.camera_id);
  if (it == cameras_.end()) {
    if (cameras_.size() >= max_cameras_) {
      out.unknown_camera_refused = true;
      return out;
    }
    it = cameras_.emplace(d.camera_id, Camera{StampMapper(settings_), {}, 0}).first;
  }
  Camera& cam = it->second;
  const std::int64_t stamp = d.t_capture_ns > 0 ? d.t_capture_ns : d.stamp_ns;
  const auto decision = cam.mapper.observe(recv_ns, stamp);
  const std::size_t drop = std::min(decision.drop_held, cam.held.size());
  cam.held.erase(cam.held.begin(), cam.held.begin() + static_cast<std::ptrdiff_t>(drop));
  if (decision.verdict == StampDecision::Verdict::Held) {
    cam.held.push_back(to_frame(d, 0));
  } else {
    const auto& release = decision.release_held_t_ns;
    for (std::size_t i = 0; i < release.size() && i < cam.held.size(); ++i) {
      cam.held[i].t_ns = release[i];
      out.frames.push_back(std::move(cam.held[i]));
    }
    cam.held.clear();
    out.frames.push_back(to_frame(d, decision.t_ns));
  }
  const auto& stats = cam.mapper.stats();
  if (decision.jump_ns) {
    out.warnings.push_back("camera " + d.camera_id + ": its clock stepped by " +
                           signed_seconds(*decision.jump_ns) +
                           " (offset re-anchored; frames kept)");
  }
  const auto dropped = stats.dropped_future + stats.dropped_stale;
  if (dropped > cam.dropped_reported) {
    out.warnings.push_back("camera " + d.camera_id + ": " +
                           std::to_string(dropped - cam.dropped_reported) +
                           " frame(s) dropped: stamped in the future or too old for its clock "
                           "(they never move the match's time)");
    cam.dropped_reported = dropped;
  }
  return out;
}

std::vector<proto::CameraClock> CameraClocks::status(std::int64_t wall_minus_time_ns) const {
  std::vector<proto::CameraClock> out;
  for (const auto& [id, cam] : cameras_) {
    const auto& s = cam.mapper.stats();
    proto::CameraClock c;
    c.camera_id = id;
    // offset = referee time - camera stamp; the camera's clock minus the
    // referee host's wall clock is the opposite, shifted to wall time.
    if (s.has_offset) c.offset_s = static_cast<double>(-s.offset_ns - wall_minus_time_ns) / 1e9;
    c.jitter_ms = s.jitter_ns / 1e6;
    c.age_ms = static_cast<double>(s.last_age_ns) / 1e6;
    c.frames = s.accepted;
    c.dropped_future = s.dropped_future;
    c.dropped_stale = s.dropped_stale;
    c.offset_jumps = s.jumps;
    if (s.last_jump_ns) c.last_jump_s = static_cast<double>(*s.last_jump_ns) / 1e9;
    c.warning = warning_of(s);
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace raf::referee
