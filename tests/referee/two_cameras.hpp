// Two simulated cameras over the field for the fusion's tests: each sees the
// parts' true positions through its own noise (drawn from the covariance its
// marker size, pose error and view angle give, fusion.hpp's model), at its
// own frame phase, and can be told to miss a part, to go silent or to be
// knocked (its pose jumps and its positions shift with it).
#pragma once

#include <Eigen/Cholesky>
#include <cmath>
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
  std::int64_t phase_ns = 0;
  Eigen::Vector2d knock_shift_mm = Eigen::Vector2d::Zero();  // while knocked
  bool knocked = false;
  std::set<int> hidden;  // parts it cannot see now
  // Its noise against what fusion.hpp's model says of it: below 1 it is
  // better than the model (the simulator's renders are, by far).
  double noise_scale = 1;
  std::mt19937 rng{7};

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
    d.camera_pose = pose;
    std::normal_distribution<double> unit(0, 1);
    for (const auto& [part, p] : truth) {
      if (hidden.count(part)) continue;
      const Eigen::Vector3d at(p.x(), p.y(), 65);
      const double side = marker_side_px(at);
      const auto cov =
          referee::sighting_cov(position_mm, at, 40.0 / side, reprojection_error_px, settings);
      const Eigen::Matrix2d l = cov.llt().matrixL();
      Eigen::Vector2d seen = p + noise_scale * (l * Eigen::Vector2d(unit(rng), unit(rng)));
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
};

}  // namespace raf::test
