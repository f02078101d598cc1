// The simulator's camera model as raf-camera's intrinsics. Header-only: only
// code that links raf_sim includes it (the sim source, its tests and bench).
#pragma once

#include "raf/camera/intrinsics.hpp"
#include "raf/sim/field_sim.hpp"

namespace raf::camera {

inline Intrinsics to_intrinsics(const sim::CameraIntrinsics& c) {
  Intrinsics k;
  k.camera_matrix = c.camera_matrix().clone();
  k.dist_coeffs = c.dist_coeffs().clone();
  k.image_size = {c.width, c.height};
  return k;
}

}  // namespace raf::camera
