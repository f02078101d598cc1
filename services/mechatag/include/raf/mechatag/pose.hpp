// The marker's 6-DoF pose from its two circles (known radii and spacing):
// Levenberg-Marquardt over (rvec, t), with the analytic Jacobian, minimising
// the Sampson (first-order geometric) distances of the sub-pixel rim points
// to the rims predicted by the pose.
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
  // With PoseOptions::rim_bias: how far outside the circles' images the edge
  // points lie, the same for every point (px; the edge finder's bias on a
  // blurred rim), estimated with the pose.
  double rim_bias_px = 0;
  cv::Matx33d R() const;
  cv::Vec3d normal() const;  // the plate's +z in the camera frame
};

// The image of a circle of the marker (index 0 small, 1 large) under a pose;
// depth_mm > 0: the same circle that far into the part (a through hole's
// bottom rim is its top rim translated by the plate's thickness).
ConicMat predicted_rim(const MarkerSpec& marker, int hole, const cv::Matx33d& K,
                       const cv::Vec3d& rvec, const cv::Vec3d& tvec, double depth_mm = 0);

// rim_bias: fit, besides the pose, one offset of every edge point outside
// the circles' images (rim_bias_px). An edge finder's bias on a blurred rim
// is nearly the same all round both holes; without the offset the pose
// explains it by a tilt (every point 0.3 px inside: a face-on plate 5.4
// degrees off, test Pose.AnOffsetOfEveryRimPointIsNotTakenForATilt).
// Two sizes and a spacing fix the distance and the offset apart.
struct PoseOptions {
  bool rim_bias = false;
};

// rim_points are undistorted pixel coordinates; ellipses are their fits.
std::optional<MarkerPoseEstimate> estimate_marker_pose(
    const MarkerSpec& marker, const cv::Matx33d& K,
    const std::array<std::vector<cv::Point2d>, 2>& rim_points,
    const std::array<EllipseParams, 2>& ellipses, const PoseOptions& options = {});

// One hole's edge points for the wall-aware pose: those on its top rim, and
// those where the rim's edge merged with the wall's far edge, which lie
// somewhere between the top rim and the rim depth_mm below (they only bound).
// Points on the edge of the hole's opening (what is seen through both rims,
// bounded by the nearer of the two) serve a first, classification-free pass.
struct RimObservations {
  std::vector<cv::Point2d> on_rim;
  std::vector<cv::Point2d> within_wall;
  std::vector<cv::Point2d> on_opening;
};

// The same minimisation started from a known pose, the within-wall points
// penalised only when outside their band.
std::optional<MarkerPoseEstimate> refine_marker_pose(const MarkerSpec& marker, const cv::Matx33d& K,
                                                     const std::array<RimObservations, 2>& obs,
                                                     const MarkerPoseEstimate& start,
                                                     const PoseOptions& options = {});

}  // namespace raf::mechatag
