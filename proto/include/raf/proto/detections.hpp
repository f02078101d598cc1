// raf.detections/1 (topic "detections") and raf.camera.status/1 (topic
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
  double x = 0, y = 0, z = 0;  // field mm (smoothed unless smoothing is off)
  double yaw_deg = 0;
  std::string state;                   // "new", "stationary", "moving", "invalid", "raw"
  std::optional<double> raw_x, raw_y;  // this frame's measurement before smoothing
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(PartObservation, id, x, y, z, yaw_deg, state, raw_x,
                                                raw_y)

struct Detections {
  static inline const SchemaId kSchema{"raf.detections", 1};
  static inline const std::string kTopic = "detections";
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
