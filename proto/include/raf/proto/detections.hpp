// raf.detections/2 (topic "detections") and raf.camera.status/1 (topic
// "camera.status"), published by raf-camera.
#pragma once

#include <array>
#include <vector>

#include "raf/proto/codec.hpp"

namespace raf::proto {

struct CameraPose {
  std::array<double, 3> rvec{};         // Rodrigues, field -> camera
  std::array<double, 3> tvec_mm{};      // field -> camera
  std::array<double, 3> position_mm{};  // camera centre in the field frame
  double reprojection_error_px = 0;     // RMS over the inlier corners
  int markers_used = 0;                 // field markers in the solution
  int markers_rejected = 0;             // outliers rejected by RANSAC
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(CameraPose, rvec, tvec_mm, position_mm, reprojection_error_px,
                                   markers_used, markers_rejected)

struct MarkerObservation {
  int id = 0;
  std::string kind;  // "floor", "wall" or "part"
  std::array<std::array<double, 2>, 4> corners_px{};
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(MarkerObservation, id, kind, corners_px)

struct PartObservation {
  int id = 0;
  double x_mm = 0, y_mm = 0, z_mm = 0;  // field frame (smoothed unless smoothing is off)
  double yaw_deg = 0;
  // The regime of the camera's smoothing filter for this part: "new",
  // "stationary", "moving", "invalid" (this frame's measurement refused) or
  // "raw" (smoothing off). It is not a verdict on stillness: whether a part
  // stood still long enough to count as placed is the referee's rule
  // (rules.json placement_still_mm, placement_dwell_s), decided once, on the
  // fused track.
  std::string smoothing;
  std::optional<double> raw_x_mm, raw_y_mm;  // this frame's measurement before smoothing
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(PartObservation, id, x_mm, y_mm, z_mm, yaw_deg,
                                                smoothing, raw_x_mm, raw_y_mm)

struct Detections {
  static inline const SchemaId kSchema{"raf.detections", 2};
  static inline const std::string kTopic = "detections";
  // raf.detections/1 (recordings, a camera not yet upgraded) is still read:
  // decode validates it against its own schema, then upgrades it.
  static constexpr int kOldestReadableMajor = 1;
  static Json upgrade(Json doc, int major);
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  std::int64_t t_capture_ns = 0;
  std::string camera_id;
  std::int64_t frame = 0;
  bool pose_valid = false;
  std::optional<CameraPose> camera_pose;
  std::vector<MarkerObservation> markers;
  std::vector<PartObservation> parts;
  std::optional<std::string> source_name;  // offline: the image file's name
  std::optional<double> processing_ms;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Detections, seq, stamp_ns, t_capture_ns, camera_id,
                                                frame, pose_valid, camera_pose, markers, parts,
                                                source_name, processing_ms)

struct CameraStatus {
  static inline const SchemaId kSchema{"raf.camera.status", 1};
  static inline const std::string kTopic = "camera.status";
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  std::string camera_id;
  std::string source;
  bool ok = true;
  std::string message;
  std::int64_t frames = 0;
  std::int64_t dropped = 0;
  std::optional<std::int64_t> retry_in_ms;
  // The camera's own clock: the last frame's age at publication (stamp_ns -
  // t_capture_ns) and its RFC 3550 jitter; the offset against another host
  // is the receiver's to estimate (raf.referee.state cameras).
  std::optional<double> capture_age_ms;
  std::optional<double> capture_jitter_ms;
  std::optional<double> test_stamp_offset_s;  // test-only stamp offset in force (never on site)
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(CameraStatus, seq, stamp_ns, camera_id, source, ok,
                                                message, frames, dropped, retry_in_ms,
                                                capture_age_ms, capture_jitter_ms,
                                                test_stamp_offset_s)

}  // namespace raf::proto
