// Two simulated cameras over the field for the fusion's tests: each sees the
// parts' true positions through its own noise (drawn from the covariance its
// marker size, pose error and view angle give, fusion.hpp's model), at its
// own frame phase, and can be told to miss a part, to go silent or to be
// knocked (its pose jumps and its positions shift with it). A `biased`
// camera errs instead as the simulator's do at rest: by the same offset
// frame after frame, its pose's (one shift of all its parts) plus each part
// marker's corners' (one per part), drawn once from the scatter its
// reported pose error measures (per axis 1/sqrt(2) of the RMS per corner).
#pragma once

#include <Eigen/Cholesky>
#include <cmath>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <string>

#include "raf/proto/detections.hpp"
#include "raf/referee/fusion.hpp"

namespace raf::test {

struct SimCamera {
  SimCamera(std::string camera_id, Eigen::Vector3d position)
      : id(std::move(camera_id)), position_mm(std::move(position)) {}
  std::string id;
  Eigen::Vector3d position_mm;
  double focal_px = 1400;
  double reprojection_error_px = 0.3;
  int markers_used = 20;
  bool biased = false;
  std::int64_t phase_ns = 0;
  Eigen::Vector2d knock_shift_mm = Eigen::Vector2d::Zero();  // while knocked
  bool knocked = false;
  std::set<int> hidden;  // parts it cannot see now
  // Its noise against what fusion.hpp's model says of it: below 1 it is
  // better than the model (the simulator's renders are, by far).
  double noise_scale = 1;
  std::mt19937 rng{7};
  std::map<int, Eigen::Vector2d> part_draw;  // biased: each part's, in the image (unit normal)
  std::optional<Eigen::Vector2d> pose_draw;  // biased: its pose's shift on the floor (unit normal)

  double marker_side_px(const Eigen::Vector3d& part) const {
    return focal_px * 40.0 / (position_mm - part).norm();
  }

  // One frame: the parts it sees at their true positions plus its noise.
  proto::Detections frame(std::int64_t t_ns, std::int64_t n,
                          const std::map<int, Eigen::Vector2d>& truth,
                          const referee::FusionSettings& settings) {
    proto::Detections d;
    d.seq = static_cast<std::uint64_t>(n + 1);
    d.t_capture_ns = d.stamp_ns = t_ns;
    d.camera_id = id;
    d.frame = n;
    d.pose_valid = true;
    proto::CameraPose pose;
    Eigen::Vector3d shown = position_mm;
    if (knocked) shown += Eigen::Vector3d(120, -80, 0);
    pose.position_mm = {shown.x(), shown.y(), shown.z()};
    pose.reprojection_error_px = reprojection_error_px;
    pose.markers_used = markers_used;
    d.camera_pose = pose;
    std::normal_distribution<double> unit(0, 1);
    for (const auto& [part, p] : truth) {
      if (hidden.count(part)) continue;
      const Eigen::Vector3d at(p.x(), p.y(), 65);
      const double side = marker_side_px(at);
      Eigen::Vector2d seen = p;
      if (biased) {
        seen += bias_at(part, at, 40.0 / side);
      } else {
        const auto cov = referee::sighting_cov(position_mm, at, 40.0 / side,
                                               {reprojection_error_px, markers_used}, settings);
        const Eigen::Matrix2d l = cov.llt().matrixL();
        seen += noise_scale * (l * Eigen::Vector2d(unit(rng), unit(rng)));
      }
      if (knocked) seen += knock_shift_mm;
      proto::PartObservation o;
      o.id = part;
      o.x_mm = seen.x();
      o.y_mm = seen.y();
      o.raw_x_mm = seen.x();
      o.raw_y_mm = seen.y();
      o.z_mm = 65;
      o.smoothing = "moving";
      d.parts.push_back(o);
      proto::MarkerObservation m;
      m.id = part;
      m.kind = "part";
      m.corners_px = {{{0, 0}, {side, 0}, {side, side}, {0, side}}};
      d.markers.push_back(m);
    }
    return d;
  }

  // A biased camera's error at a part: the marker centre's offset in the
  // image (the mean of 4 corners') seen on the floor (a pixel spans
  // mm_per_px across the line of sight, 1/cos(theta) more along it), plus
  // its pose's shift (a fit of 6 parameters to 8 n corner coordinates).
  Eigen::Vector2d bias_at(int part, const Eigen::Vector3d& at, double mm_per_px) {
    std::normal_distribution<double> unit(0, 1);
    const auto draw = [&] { return Eigen::Vector2d(unit(rng), unit(rng)); };
    if (!part_draw.count(part)) part_draw[part] = draw();
    if (!pose_draw) pose_draw = draw();
    const double corner_px = reprojection_error_px / std::sqrt(2.0);
    const Eigen::Vector2d image = part_draw[part] * corner_px / 2;
    const Eigen::Vector2d ground = at.head<2>() - position_mm.head<2>();
    const Eigen::Vector2d u = ground.normalized(), v(-u.y(), u.x());
    const double cos_theta = (position_mm.z() - at.z()) / (position_mm - at).norm();
    const Eigen::Vector2d on_floor = mm_per_px * (image.x() / cos_theta * u + image.y() * v);
    const double pose_px = corner_px * std::sqrt(6.0 / (8.0 * markers_used));
    return on_floor + *pose_draw * pose_px * mm_per_px;
  }
};

}  // namespace raf::test
