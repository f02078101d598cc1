// OpenCV predefined ArUco dictionaries by name ("DICT_5X5_100", ...).
#pragma once

#include <opencv2/aruco.hpp>
#include <string>

#include "raf/result.hpp"

namespace raf::camera {

// The dictionary of that name, or an error listing the known names.
Result<cv::Ptr<cv::aruco::Dictionary>> dictionary_by_name(const std::string& name);

}  // namespace raf::camera
