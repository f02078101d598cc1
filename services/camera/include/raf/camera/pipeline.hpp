// One frame in, one FrameResult out: detection, the camera pose on the field
// markers, every part on its plane, smoothing. The result becomes the wire's
// raf.detections/2 in one place, to_detections().
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "raf/camera/extrinsics.hpp"
#include "raf/camera/marker_detector.hpp"
#include "raf/camera/part_pose.hpp"
#include "raf/camera/smoothing.hpp"
#include "raf/field.hpp"
#include "raf/intrinsics_cv.hpp"
#include "raf/proto/detections.hpp"

namespace raf::camera {

// Where the last frame's time went, ms.
struct PipelineTimes {
  StageTimes detection;
  double pose_ms = 0;   // the camera pose on the field markers
  double parts_ms = 0;  // parts on their planes and smoothing
  double total_ms = 0;  // the whole of process(), grey conversion included
};

// How far a frame got: no marker of ours, markers but no camera pose (too
// few field markers, or their solution refused), or a pose.
enum class FrameState { NoMarkers, NoPose, Posed };
const char* to_string(FrameState state);

// One part in one frame: its measurement on its plane, and what the
// smoothing made of it (the measurement itself when smoothing is off).
struct PartResult {
  int id = 0;
  double z_mm = 0;      // the plane: the part's top marker height
  PlanarPose measured;  // this frame alone
  PlanarPose smoothed;
  std::string smoothing;  // the filter's regime: "new", "stationary", "moving", "invalid", "raw"
};

struct FrameResult {
  std::int64_t frame = 0;
  std::int64_t t_capture_ns = 0;
  std::vector<DetectedMarker> markers;  // ours only: field markers and parts
  std::optional<PoseEstimate> pose;
  std::vector<PartResult> parts;  // only with a pose
  PipelineTimes times;
  FrameState state = FrameState::NoMarkers;
};

struct PipelineSettings {
  std::string camera_id = "cam0";
  DetectorSettings detector;
  ExtrinsicsSettings extrinsics;
  SmoothingSettings smoothing;
  bool smoothing_enabled = true;
  PartCornerGate part_corners;
  bool report_markers = true;  // include every marker's corners in the message
};

class CameraPipeline {
 public:
  // Fails on an unknown dictionary name in the field.
  static Result<std::unique_ptr<CameraPipeline>> create(Field field, PartsConfig parts,
                                                        Intrinsics intrinsics,
                                                        PipelineSettings settings);

  // image: BGR or gray, at the intrinsics' resolution (another size is
  // handled by scaling the intrinsics, for a binned mode of the same sensor).
  FrameResult analyse(const cv::Mat& image, std::int64_t frame, std::int64_t t_capture_ns);
  // The wire's message for a result (seq numbered here; stamp_ns, the time of
  // publication, is the caller's).
  proto::Detections to_detections(const FrameResult& result);
  // analyse() then to_detections().
  proto::Detections process(const cv::Mat& image, std::int64_t frame, std::int64_t t_capture_ns);

  // Replaces the intrinsics (the simulator's source changes them per scenario).
  void set_intrinsics(Intrinsics intrinsics);
  const Intrinsics& intrinsics() const { return intrinsics_; }
  MarkerDetector& detector() { return detector_; }
  const PipelineTimes& last_times() const { return last_times_; }

 private:
  CameraPipeline(Field field, PartsConfig parts, Intrinsics intrinsics, PipelineSettings settings,
                 cv::Ptr<cv::aruco::Dictionary> dictionary);
  const Intrinsics& intrinsics_for(cv::Size size);
  std::vector<PartResult> find_parts(const std::vector<DetectedMarker>& markers,
                                     const PoseEstimate& pose, const Intrinsics& k,
                                     std::int64_t t_capture_ns);

  Field field_;
  PartsConfig parts_;
  Intrinsics intrinsics_;
  Intrinsics scaled_;  // intrinsics_ at the last frame's size
  PipelineSettings settings_;
  MarkerDetector detector_;
  ExtrinsicsEstimator extrinsics_;
  PartSmoother smoother_;
  std::uint64_t seq_ = 0;
  PipelineTimes last_times_;
};

}  // namespace raf::camera
