#include "raf/camera/part_pose.hpp"

#include <cmath>
#include <opencv2/calib3d.hpp>

namespace raf::camera {

std::optional<PlanarPose> part_pose_on_plane(const std::array<cv::Point2f, 4>& corners_px,
                                             const Intrinsics& k, const cv::Vec3d& rvec,
                                             const cv::Vec3d& tvec, double height_mm,
                                             double marker_size_mm) {
  std::vector<cv::Point2d> distorted(corners_px.begin(), corners_px.end()), normalized;
  cv::undistortPoints(distorted, normalized, camera_matrix(k), dist_coeffs(k));
  cv::Matx33d r;
  cv::Rodrigues(rvec, r);
  const cv::Matx33d rt = r.t();
  const cv::Vec3d centre = -(rt * tvec);

  std::array<cv::Vec2d, 4> on_plane;
  for (int i = 0; i < 4; ++i) {
    const cv::Vec3d dir = rt * cv::Vec3d(normalized[i].x, normalized[i].y, 1.0);
    if (std::abs(dir[2]) < 1e-9) return std::nullopt;  // ray parallel to the plane
    const double s = (height_mm - centre[2]) / dir[2];
    if (s <= 0) return std::nullopt;  // plane behind the camera
    const cv::Vec3d p = centre + s * dir;
    on_plane[i] = {p[0], p[1]};
  }

  // Rigid 2D fit of the model square: the centre is the mean, the rotation
  // the one that best aligns the model corners with the measured ones.
  const double a = marker_size_mm / 2.0;
  const std::array<cv::Vec2d, 4> model = {{{-a, a}, {a, a}, {a, -a}, {-a, -a}}};
  cv::Vec2d mean(0, 0);
  for (const auto& p : on_plane) mean += p / 4.0;
  double dot = 0, cross = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Vec2d q = on_plane[i] - mean;
    dot += model[i].dot(q);
    cross += model[i][0] * q[1] - model[i][1] * q[0];
  }
  const double theta = std::atan2(cross, dot);
  double sq = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Vec2d m(std::cos(theta) * model[i][0] - std::sin(theta) * model[i][1],
                      std::sin(theta) * model[i][0] + std::cos(theta) * model[i][1]);
    const cv::Vec2d d = on_plane[i] - mean - m;
    sq += d.dot(d);
  }
  PlanarPose pose;
  pose.x_mm = mean[0];
  pose.y_mm = mean[1];
  pose.yaw_deg = theta * 180.0 / CV_PI;
  pose.fit_error_mm = std::sqrt(sq / 4.0);
  double side_px = 0;
  for (int i = 0; i < 4; ++i)
    side_px += cv::norm(cv::Point2d(corners_px[i]) - cv::Point2d(corners_px[(i + 1) % 4])) / 4.0;
  pose.fit_error_px = pose.fit_error_mm * side_px / marker_size_mm;
  return pose;
}

}  // namespace raf::camera
