// Intrinsics as OpenCV YAML: camera_matrix, distortion_coefficients,
// image_width, image_height, rms (the calibration's RMS error). Loading
// refuses non-finite values and a file nested deeper than 32 levels or
// larger than 1 MiB (checked before OpenCV's recursive parser sees it).
#pragma once

#include <filesystem>
#include <string>

#include "raf/camera/calibration.hpp"
#include "raf/intrinsics_cv.hpp"
#include "raf/result.hpp"

namespace raf::camera {

Result<Intrinsics> load_intrinsics(const std::filesystem::path& file);
// OK when the frames are the calibrated size or an exact binning of it (the
// same integer factor on both sides); otherwise an error naming both sizes.
Status check_frame_size(const Intrinsics& intrinsics, cv::Size frame);
Status save_intrinsics(const std::filesystem::path& file, const CalibrationResult& result);

}  // namespace raf::camera
