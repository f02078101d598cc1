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

proto::Detections CameraPipeline::process(const cv::Mat& image, std::int64_t frame,
                                          std::int64_t t_capture_ns) {
  const auto start = std::chrono::steady_clock::now();
  proto::Detections out;
  out.seq = ++seq_;
  out.t_capture_ns = t_capture_ns;
  out.camera_id = settings_.camera_id;
  out.frame = frame;

  cv::Mat gray = image;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  const Intrinsics& k = intrinsics_for(gray.size());

  const Detection detection = detector_.detect(gray, t_capture_ns);
  last_times_ = {};
  last_times_.detection = detection.times;
  const std::vector<DetectedMarker>& markers = detection.markers;
  if (settings_.report_markers) {
    for (const auto& m : markers) {
      const FieldMarker* fm = field_.marker(m.id);
      if (!fm && !parts_.part(m.id)) continue;  // not ours: ignored
      proto::MarkerObservation obs;
      obs.id = m.id;
      obs.kind = fm ? kind_name(fm->kind) : "part";
      for (int c = 0; c < 4; ++c) obs.corners_px[c] = {m.corners[c].x, m.corners[c].y};
      out.markers.push_back(obs);
    }
  }

  auto step = std::chrono::steady_clock::now();
  const auto pose = extrinsics_.estimate(markers, k);
  last_times_.pose_ms = ms_since(step);
  if (pose) {
    out.pose_valid = true;
    proto::CameraPose cp;
    const cv::Vec3d position = pose->position_mm();
    for (int i = 0; i < 3; ++i)
      cp.rvec[i] = pose->rvec[i], cp.tvec_mm[i] = pose->tvec[i], cp.position_mm[i] = position[i];
    cp.reprojection_error_px = pose->rms_px;
    cp.markers_used = pose->markers_used;
    cp.markers_rejected = pose->markers_rejected;
    out.camera_pose = cp;
    step = std::chrono::steady_clock::now();
    add_parts(markers, *pose, k, t_capture_ns, out);
    last_times_.parts_ms = ms_since(step);
  }
  // stamp_ns, the time of publication, is the caller's to set: a library
  // reads no clock (the capture time came in with the frame).
  out.processing_ms = last_times_.total_ms = ms_since(start);
  return out;
}

void CameraPipeline::add_parts(const std::vector<DetectedMarker>& markers, const PoseEstimate& pose,
                               const Intrinsics& k, std::int64_t t_capture_ns,
                               proto::Detections& out) {
  for (const auto& m : markers) {
    const PartSpec* spec = parts_.part(m.id);
    if (!spec) continue;
    auto measured = part_pose_on_plane(m.corners, k, pose.rvec, pose.tvec, spec->height_mm,
                                       parts_.marker_size_mm);
    if (!measured) continue;
    // Two parts cannot carry the same id; a second sighting is a misread.
    const bool seen = std::any_of(out.parts.begin(), out.parts.end(),
                                  [&](const proto::PartObservation& p) { return p.id == m.id; });
    if (seen) continue;
    proto::PartObservation part;
    part.id = m.id;
    part.z = spec->height_mm;
    part.raw_x = measured->x_mm;
    part.raw_y = measured->y_mm;
    if (settings_.smoothing_enabled) {
      const auto s =
          smoother_.update(m.id, measured->x_mm, measured->y_mm, measured->yaw_deg, t_capture_ns);
      part.x = s.x, part.y = s.y, part.yaw_deg = s.yaw_deg, part.state = s.state;
    } else {
      part.x = measured->x_mm, part.y = measured->y_mm, part.yaw_deg = measured->yaw_deg;
      part.state = "raw";
    }
    out.parts.push_back(part);
  }
}

}  // namespace raf::camera
