// The camera pose from the field's markers, every frame.
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "raf/camera/marker_detector.hpp"
#include "raf/field.hpp"
#include "raf/intrinsics_cv.hpp"

namespace raf::camera {

struct ExtrinsicsSettings {
  int min_markers = 4;               // fewer inlier markers: no pose this frame
  double max_marker_error_px = 3.0;  // a marker whose corners reproject worse is an outlier
  double max_rms_px = 3.0;           // a solution worse than this is not accepted
  double ransac_threshold_px = 4.0;  // per corner, for the fresh solve
  bool use_previous_pose = true;
};

struct PoseEstimate {
  cv::Vec3d rvec;  // field -> camera (Rodrigues)
  cv::Vec3d tvec;  // mm
  double rms_px = 0;
  int markers_used = 0;
  int markers_rejected = 0;
  bool seeded = false;  // refined from the previous frame's pose
  std::vector<int> inlier_ids;

  cv::Vec3d position_mm() const;  // camera centre in the field frame
};

class ExtrinsicsEstimator {
 public:
  ExtrinsicsEstimator(const Field& field, ExtrinsicsSettings settings);

  // The pose from the field markers among `markers` (others are ignored).
  // nullopt when too few markers agree; the previous pose is then kept as a
  // seed for the next frame.
  std::optional<PoseEstimate> estimate(const std::vector<DetectedMarker>& markers,
                                       const Intrinsics& intrinsics);
  void reset() { previous_.reset(); }

 private:
  struct Correspondences;
  std::optional<PoseEstimate> seeded_solve(const Correspondences& c, const Intrinsics& k) const;
  std::optional<PoseEstimate> fresh_solve(const Correspondences& c, const Intrinsics& k) const;
  std::optional<PoseEstimate> refine_on_inliers(const Correspondences& c, const Intrinsics& k,
                                                cv::Vec3d rvec, cv::Vec3d tvec) const;

  const Field& field_;
  ExtrinsicsSettings settings_;
  std::optional<PoseEstimate> previous_;
};

}  // namespace raf::camera
