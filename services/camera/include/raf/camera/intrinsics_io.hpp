// Intrinsics as OpenCV YAML: camera_matrix, distortion_coefficients,
// image_width, image_height, rms (the calibration's RMS error).
#pragma once

#include <filesystem>
#include <string>

#include "raf/camera/calibration.hpp"
#include "raf/camera/intrinsics.hpp"
#include "raf/result.hpp"

namespace raf::camera {

Result<Intrinsics> load_intrinsics(const std::filesystem::path& file);
Status save_intrinsics(const std::filesystem::path& file, const CalibrationResult& result);

}  // namespace raf::camera
