// One frame in, one raf.detections/1 message out: detection, the camera
// pose on the field markers, every part on its plane, smoothing.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "raf/camera/extrinsics.hpp"
#include "raf/camera/marker_detector.hpp"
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

struct PipelineSettings {
  std::string camera_id = "cam0";
  DetectorSettings detector;
  ExtrinsicsSettings extrinsics;
  SmoothingSettings smoothing;
  bool smoothing_enabled = true;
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
  void add_parts(const std::vector<DetectedMarker>& markers, const PoseEstimate& pose,
                 const Intrinsics& k, std::int64_t t_capture_ns, proto::Detections& out);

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
