// Readers of the simulator's recurring JSON values (internal to raf_sim):
// vectors, lens distortion and camera intrinsics, each failing with the key.
#pragma once

#include <array>
#include <opencv2/core.hpp>

#include "raf/json_file.hpp"
#include "raf/sim/field_sim.hpp"

namespace raf::sim {

// [x, y, z]
cv::Vec3d read_vec3(const JsonReader& r);
// [k1, k2, p1, p2, k3]
std::vector<double> read_dist(const JsonReader& r);
// {width_px, height_px, fx, fy, cx, cy} and, if present, "dist".
Intrinsics read_intrinsics(const JsonReader& r);

}  // namespace raf::sim
