// A part's position from its top marker, the camera pose and the known height.
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <optional>

#include "raf/intrinsics_cv.hpp"

namespace raf::camera {

struct PlanarPose {
  double x_mm = 0, y_mm = 0;  // centre of the marker in the field frame
  double yaw_deg = 0;         // rotation about +z of the marker's top edge from +y
  double fit_error_mm = 0;    // RMS distance of the corners from the fitted square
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
