// The marker's 6-DoF pose from its two circles (known radii and spacing):
// Levenberg-Marquardt over (rvec, t) minimising the geometric distances of
// the sub-pixel rim points to the rims predicted by the pose.
//
// Marker frame: origin on the top face half way between the hole centres, +x
// from the small hole to the large one, +z into the part (away from a camera
// that faces it); x_cam = R x_marker + t.
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "raf/mechatag/config.hpp"
#include "raf/mechatag/ellipse.hpp"

namespace raf::mechatag {

struct MarkerPoseEstimate {
  cv::Vec3d rvec;
  cv::Vec3d tvec_mm;
  double rms_px = 0;  // of the rim points against the predicted rims
  cv::Matx33d R() const;
  cv::Vec3d normal() const;  // the plate's +z in the camera frame
};

// The image of a circle of the marker (index 0 small, 1 large) under a pose.
ConicMat predicted_rim(const MarkerSpec& marker, int hole, const cv::Matx33d& K,
                       const cv::Vec3d& rvec, const cv::Vec3d& tvec);

// rim_points are undistorted pixel coordinates; ellipses are their fits.
std::optional<MarkerPoseEstimate> estimate_marker_pose(
    const MarkerSpec& marker, const cv::Matx33d& K,
    const std::array<std::vector<cv::Point2d>, 2>& rim_points,
    const std::array<EllipseParams, 2>& ellipses);

}  // namespace raf::mechatag
