// Image folders: files in name order, capture times, and reading a file
// that may be corrupt or truncated without trusting the decoder to notice.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "raf/result.hpp"

namespace raf::camera {

// Image files (png, jpg, jpeg, bmp, tif, tiff, pgm, ppm) of a folder, sorted by name.
Result<std::vector<std::filesystem::path>> list_images(const std::filesystem::path& dir);

// DIR/timestamps.txt: "name t_ns" per line. Empty when the file is absent;
// an error names the line that does not parse.
Result<std::map<std::string, std::int64_t>> load_timestamps(const std::filesystem::path& dir);

// Decodes a file; a truncated JPEG or PNG (no end marker) is an error even
// when the decoder would return a half-grey image.
Result<cv::Mat> read_image(const std::filesystem::path& file, int flags);

}  // namespace raf::camera
