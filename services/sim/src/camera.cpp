// Camera model: OpenCV pinhole with distortion; poses built from eye/target.
#include <opencv2/calib3d.hpp>

#include "json_read.hpp"
#include "raf/json_file.hpp"
#include "raf/sim/field_sim.hpp"

namespace raf::sim {

cv::Vec3d CameraPose::position_mm() const {
  cv::Matx33d r;
  cv::Rodrigues(rvec, r);
  return -(r.t() * tvec_mm);
}

CameraPose CameraPose::look_at(const cv::Vec3d& eye_mm, const cv::Vec3d& target_mm) {
  const cv::Vec3d forward = cv::normalize(target_mm - eye_mm);
  // Image up towards +z; when looking (almost) straight down, towards +y.
  cv::Vec3d up(0, 0, 1);
  if (std::abs(forward.dot(up)) > 0.999) up = cv::Vec3d(0, 1, 0);
  const cv::Vec3d right = cv::normalize(forward.cross(up));
  const cv::Vec3d down = forward.cross(right);
  const cv::Matx33d r(right[0], right[1], right[2], down[0], down[1], down[2], forward[0],
                      forward[1], forward[2]);
  CameraPose pose;
  cv::Rodrigues(r, pose.rvec);
  pose.tvec_mm = -(r * eye_mm);
  return pose;
}

std::vector<cv::Point2d> project_points(const Intrinsics& intrinsics, const CameraPose& pose,
                                        const std::vector<cv::Point3d>& points_mm) {
  std::vector<cv::Point2d> out;
  if (points_mm.empty()) return out;
  cv::projectPoints(points_mm, pose.rvec, pose.tvec_mm, camera_matrix(intrinsics),
                    dist_coeffs(intrinsics), out);
  return out;
}

}  // namespace raf::sim
