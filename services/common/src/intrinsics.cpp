#include "raf/intrinsics.hpp"

#include <cmath>

namespace raf {

Intrinsics Intrinsics::scaled_to(int new_width, int new_height) const {
  Intrinsics out = *this;
  out.width = new_width;
  out.height = new_height;
  if (width <= 0 || height <= 0 || (new_width == width && new_height == height)) return out;
  const double sx = double(new_width) / width;
  const double sy = double(new_height) / height;
  // Pixel centres: x' + 0.5 = s (x + 0.5).
  out.fx = fx * sx;
  out.fy = fy * sy;
  out.cx = (cx + 0.5) * sx - 0.5;
  out.cy = (cy + 0.5) * sy - 0.5;
  return out;
}

Status Intrinsics::fits_frames(int frame_width, int frame_height) const {
  if (frame_width == width && frame_height == height) return Ok{};
  // The same sensor binned (3280x2464 calibrated, 1640x1232 read): an exact
  // integer factor on both sides keeps the calibration valid.
  const bool binned = frame_width > 0 && frame_height > 0 && width % frame_width == 0 &&
                      height % frame_height == 0 && width / frame_width == height / frame_height;
  if (binned) return Ok{};
  return make_error("the intrinsics are for " + std::to_string(width) + "x" +
                        std::to_string(height) + " images but the frames are " +
                        std::to_string(frame_width) + "x" + std::to_string(frame_height) +
                        ": calibrate at this size (raf-calibrate), or read the camera at the "
                        "calibrated size or an exact binning of it",
                    ErrorCode::Config);
}

Status Intrinsics::valid() const {
  for (double v : {fx, fy, cx, cy})
    if (!std::isfinite(v)) return make_error("camera_matrix: a value is not finite (NaN or inf)");
  for (double v : dist)
    if (!std::isfinite(v))
      return make_error("distortion_coefficients: a value is not finite (NaN or inf)");
  if (fx <= 0 || fy <= 0) return make_error("camera_matrix: fx, fy <= 0");
  return Ok{};
}

}  // namespace raf
