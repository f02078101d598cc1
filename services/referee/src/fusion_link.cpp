#include "raf/referee/fusion_link.hpp"

#include <algorithm>

#include "raf/referee/service.hpp"

namespace raf::referee {

std::vector<std::string> camera_endpoints(const ServiceOptions& options) {
  if (options.cameras_connect.empty()) return {options.detections_connect};
  return options.cameras_connect;
}

std::optional<FusionSettings> fusion_settings(const ServiceOptions& options) {
  const bool several = camera_endpoints(options).size() > 1;
  FusionSettings s = options.fusion;
  if (options.tracking == "kalman") {
    s.tracking = Tracking::Kalman;
    return s;
  }
  if (!several) return std::nullopt;
  s.tracking = options.tracking == "camera" ? Tracking::Camera : Tracking::Kalman;
  return s;
}

void PendingFrames::remember(const proto::Detections& d, const FusionSettings& settings) {
  if (pending_.size() >= kMaxPending) pending_.pop_front();  // dropped by its clock long ago
  pending_.push_back(camera_frame(d, 0, settings));
}

std::optional<CameraFrame> PendingFrames::take(const DetectionsFrame& timed) {
  const auto it = std::find_if(pending_.rbegin(), pending_.rend(), [&](const CameraFrame& f) {
    return f.camera_id == timed.camera_id && f.frame == timed.frame;
  });
  if (it == pending_.rend()) return std::nullopt;
  CameraFrame out = std::move(*it);
  pending_.erase(std::next(it).base());
  out.t_ns = timed.t_ns;
  return out;
}

void add_fusion(proto::RefereeState& state, const Fusion& fusion, std::int64_t now_ns) {
  const auto cameras = fusion.cameras(now_ns);
  for (auto& clock : state.cameras) {
    const auto it = std::find_if(cameras.begin(), cameras.end(),
                                 [&](const auto& c) { return c.camera_id == clock.camera_id; });
    if (it == cameras.end()) continue;
    clock.fusion = it->set_aside ? "set_aside" : it->silent ? "silent" : "used";
    if (it->set_aside) clock.set_aside_reason = it->reason;
    clock.frames_set_aside = it->frames_set_aside;
    clock.times_set_aside = it->times_set_aside;
  }
  // The tracks at the latest frame's time, as the parts' positions are (the
  // frames reach the referee a pipeline's time after their capture).
  for (auto& part : state.parts) {
    const auto fused = fusion.part(part.id, fusion.latest_ns());
    if (!fused) continue;
    const auto& e = fused->estimate;
    if (fusion.settings().tracking == Tracking::Kalman) {
      part.vx_mm_s = e.velocity.x();
      part.vy_mm_s = e.velocity.y();
    }
    part.cov_mm2 =
        std::array<double, 3>{e.position_cov(0, 0), e.position_cov(0, 1), e.position_cov(1, 1)};
    part.seen_by = fused->cameras;
  }
}

}  // namespace raf::referee
