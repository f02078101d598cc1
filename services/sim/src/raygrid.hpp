// Per-camera precomputation: the undistorted viewing ray through every pixel
// corner, the exact inverse of OpenCV's distortion model (internal).
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "raf/sim/field_sim.hpp"

namespace raf::sim {

// The simulator's lens: k1 k2 p1 p2 k3 (a scenario gives five or none).
std::array<double, 5> lens_of(const Intrinsics& in);

// OpenCV's distortion of normalized coordinates (what cv::projectPoints does).
cv::Vec2d distort_normalized(const std::array<double, 5>& dist, const cv::Vec2d& xy);
// Its inverse by Newton's method; false if it does not converge.
bool undistort_normalized(const std::array<double, 5>& dist, const cv::Vec2d& xy_distorted,
                          cv::Vec2d& xy);

struct RayGrid {
  Intrinsics intrinsics;
  int cols = 0, rows = 0;     // width + 1, height + 1 corners
  std::vector<cv::Vec2f> xy;  // normalized undistorted coordinates of corner (row, col)
  cv::Vec2d min_xy, max_xy;   // their bounding box
  double max_r2 = 0;          // largest squared radius at the image border

  explicit RayGrid(const Intrinsics& intr);
  // Corner (i, j) is the pixel position (j - 0.5, i - 0.5).
  const cv::Vec2f& at(int i, int j) const {
    return xy[std::size_t(i) * std::size_t(cols) + std::size_t(j)];
  }
  bool same_camera(const Intrinsics& other) const;
};

}  // namespace raf::sim
