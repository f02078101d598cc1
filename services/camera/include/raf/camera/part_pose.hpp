// A part's position from its top marker, the camera pose and the known height.
#pragma once

#include <algorithm>
#include <array>
#include <opencv2/core.hpp>
#include <optional>

#include "raf/intrinsics_cv.hpp"

namespace raf::camera {

struct PlanarPose {
  double x_mm = 0, y_mm = 0;  // centre of the marker in the field frame
  double yaw_deg = 0;         // rotation about +z of the marker's top edge from +y
  double fit_error_mm = 0;    // RMS distance of the corners from the fitted square
  double fit_error_px = 0;    // the same in image pixels at the marker (its sides' scale)
};

// A part's marker whose corners are further off a square of its size than
// the image's own corner noise allows is partly hidden (a robot's gripper
// over a corner or over its quiet zone pulls that corner by pixels) or
// misread: its position would be off by millimetres, so it is not reported.
// The noise is the camera pose's reprojection RMS over the field markers,
// this frame's, so the gate follows blur and binning.
struct PartCornerGate {
  double min_px = 0.8;  // the gate never below this (0: no gate)
  double ratio = 4.0;   // times the pose's reprojection RMS
  double limit_px(double pose_rms_px) const { return std::max(min_px, ratio * pose_rms_px); }
  bool passes(const PlanarPose& p, double pose_rms_px) const {
    return min_px <= 0 || p.fit_error_px <= limit_px(pose_rms_px);
  }
};

// The corners (OpenCV order, distorted px) are undistorted into rays, the rays
// are intersected with the plane z = height_mm, and a square of the marker's
// size is fitted to the four points by least squares (a rigid 2D fit, so the
// centre is their mean and the yaw the best rotation of the model square).
std::optional<PlanarPose> part_pose_on_plane(const std::array<cv::Point2f, 4>& corners_px,
                                             const Intrinsics& intrinsics, const cv::Vec3d& rvec,
                                             const cv::Vec3d& tvec, double height_mm,
                                             double marker_size_mm);

}  // namespace raf::camera
