#include "raf/camera/pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <opencv2/imgproc.hpp>

#include "raf/camera/dictionary.hpp"
#include "raf/camera/part_pose.hpp"

namespace raf::camera {

namespace {

const char* kind_name(MarkerKind kind) {
  return kind == MarkerKind::Wall ? "wall" : "floor";
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

Result<std::unique_ptr<CameraPipeline>> CameraPipeline::create(Field field, PartsConfig parts,
                                                               Intrinsics intrinsics,
                                                               PipelineSettings settings) {
  auto dictionary = dictionary_by_name(field.dictionary);
  if (!dictionary) return dictionary.error();
  return std::unique_ptr<CameraPipeline>(new CameraPipeline(
      std::move(field), std::move(parts), std::move(intrinsics), std::move(settings), *dictionary));
}

CameraPipeline::CameraPipeline(Field field, PartsConfig parts, Intrinsics intrinsics,
                               PipelineSettings settings, cv::Ptr<cv::aruco::Dictionary> dictionary)
    : field_(std::move(field)),
      parts_(std::move(parts)),
      intrinsics_(std::move(intrinsics)),
      scaled_(intrinsics_),
      settings_(std::move(settings)),
      detector_(std::move(dictionary), settings_.detector),
      extrinsics_(field_, settings_.extrinsics),
      smoother_(settings_.smoothing) {}

void CameraPipeline::set_intrinsics(Intrinsics intrinsics) {
  intrinsics_ = std::move(intrinsics);
  scaled_ = intrinsics_;
  extrinsics_.reset();
}

const Intrinsics& CameraPipeline::intrinsics_for(cv::Size size) {
  if (image_size(scaled_) != size) scaled_ = intrinsics_.scaled_to(size.width, size.height);
  return scaled_;
}

const char* to_string(FrameState state) {
  switch (state) {
    case FrameState::NoMarkers:
      return "no_markers";
    case FrameState::NoPose:
      return "no_pose";
    case FrameState::Posed:
      return "posed";
  }
  return "?";
}

FrameResult CameraPipeline::analyse(const cv::Mat& image, std::int64_t frame,
                                    std::int64_t t_capture_ns) {
  const auto start = std::chrono::steady_clock::now();
  FrameResult out;
  out.frame = frame;
  out.t_capture_ns = t_capture_ns;

  cv::Mat gray = image;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  const Intrinsics& k = intrinsics_for(gray.size());

  Detection detection = detector_.detect(gray, t_capture_ns);
  out.times.detection = detection.times;
  for (auto& m : detection.markers)  // not ours: ignored
    if (field_.marker(m.id) || parts_.part(m.id)) out.markers.push_back(std::move(m));
  if (!out.markers.empty()) out.state = FrameState::NoPose;

  auto step = std::chrono::steady_clock::now();
  out.pose = extrinsics_.estimate(out.markers, k);
  out.times.pose_ms = ms_since(step);
  if (out.pose) {
    out.state = FrameState::Posed;
    step = std::chrono::steady_clock::now();
    out.parts = find_parts(out.markers, *out.pose, k, t_capture_ns);
    out.times.parts_ms = ms_since(step);
  }
  out.times.total_ms = ms_since(start);
  last_times_ = out.times;
  return out;
}

proto::Detections CameraPipeline::to_detections(const FrameResult& result) {
  proto::Detections out;
  out.seq = ++seq_;
  out.t_capture_ns = result.t_capture_ns;
  out.camera_id = settings_.camera_id;
  out.frame = result.frame;
  if (settings_.report_markers) {
    for (const auto& m : result.markers) {
      const FieldMarker* fm = field_.marker(m.id);
      proto::MarkerObservation obs;
      obs.id = m.id;
      obs.kind = fm ? kind_name(fm->kind) : "part";
      for (int c = 0; c < 4; ++c) obs.corners_px[c] = {m.corners[c].x, m.corners[c].y};
      out.markers.push_back(obs);
    }
  }
  if (const auto& pose = result.pose) {
    out.pose_valid = true;
    proto::CameraPose cp;
    const cv::Vec3d position = pose->position_mm();
    for (int i = 0; i < 3; ++i)
      cp.rvec[i] = pose->rvec[i], cp.tvec_mm[i] = pose->tvec[i], cp.position_mm[i] = position[i];
    cp.reprojection_error_px = pose->rms_px;
    cp.markers_used = pose->markers_used;
    cp.markers_rejected = pose->markers_rejected;
    out.camera_pose = cp;
  }
  for (const auto& p : result.parts) {
    proto::PartObservation part;
    part.id = p.id;
    part.x_mm = p.smoothed.x_mm;
    part.y_mm = p.smoothed.y_mm;
    part.z_mm = p.z_mm;
    part.yaw_deg = p.smoothed.yaw_deg;
    part.smoothing = p.smoothing;
    part.raw_x_mm = p.measured.x_mm;
    part.raw_y_mm = p.measured.y_mm;
    out.parts.push_back(part);
  }
  out.processing_ms = result.times.total_ms;
  return out;
}

proto::Detections CameraPipeline::process(const cv::Mat& image, std::int64_t frame,
                                          std::int64_t t_capture_ns) {
  return to_detections(analyse(image, frame, t_capture_ns));
}

std::vector<PartResult> CameraPipeline::find_parts(const std::vector<DetectedMarker>& markers,
                                                   const PoseEstimate& pose, const Intrinsics& k,
                                                   std::int64_t t_capture_ns) {
  std::vector<PartResult> found;
  for (const auto& m : markers) {
    const PartSpec* spec = parts_.part(m.id);
    if (!spec) continue;
    auto measured = part_pose_on_plane(m.corners, k, pose.rvec, pose.tvec, spec->height_mm,
                                       parts_.marker_size_mm);
    if (!measured) continue;
    if (!settings_.part_corners.passes(*measured, pose.rms_px)) continue;
    // Two parts cannot carry the same id; a second sighting is a misread.
    const bool seen =
        std::any_of(found.begin(), found.end(), [&](const PartResult& p) { return p.id == m.id; });
    if (seen) continue;
    PartResult part{m.id, spec->height_mm, *measured, *measured, "raw"};
    if (settings_.smoothing_enabled) {
      const auto s =
          smoother_.update(m.id, measured->x_mm, measured->y_mm, measured->yaw_deg, t_capture_ns);
      part.smoothed.x_mm = s.x;
      part.smoothed.y_mm = s.y;
      part.smoothed.yaw_deg = s.yaw_deg;
      part.smoothing = s.state;
    }
    found.push_back(part);
  }
  return found;
}

}  // namespace raf::camera
