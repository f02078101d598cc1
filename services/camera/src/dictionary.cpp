#include "raf/camera/dictionary.hpp"

#include <array>
#include <utility>

#include "raf/camera/intrinsics.hpp"

namespace raf::camera {

namespace {

using cv::aruco::PREDEFINED_DICTIONARY_NAME;

const std::array<std::pair<const char*, PREDEFINED_DICTIONARY_NAME>, 21> kDictionaries{{
    {"DICT_4X4_50", cv::aruco::DICT_4X4_50},
    {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
    {"DICT_4X4_250", cv::aruco::DICT_4X4_250},
    {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
    {"DICT_5X5_50", cv::aruco::DICT_5X5_50},
    {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
    {"DICT_5X5_250", cv::aruco::DICT_5X5_250},
    {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
    {"DICT_6X6_50", cv::aruco::DICT_6X6_50},
    {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
    {"DICT_6X6_250", cv::aruco::DICT_6X6_250},
    {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
    {"DICT_7X7_50", cv::aruco::DICT_7X7_50},
    {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
    {"DICT_7X7_250", cv::aruco::DICT_7X7_250},
    {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
    {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL},
    {"DICT_APRILTAG_16h5", cv::aruco::DICT_APRILTAG_16h5},
    {"DICT_APRILTAG_25h9", cv::aruco::DICT_APRILTAG_25h9},
    {"DICT_APRILTAG_36h10", cv::aruco::DICT_APRILTAG_36h10},
    {"DICT_APRILTAG_36h11", cv::aruco::DICT_APRILTAG_36h11},
}};

}  // namespace

Result<cv::Ptr<cv::aruco::Dictionary>> dictionary_by_name(const std::string& name) {
  for (const auto& [known, id] : kDictionaries)
    if (name == known) return cv::aruco::getPredefinedDictionary(id);
  std::string names;
  for (const auto& entry : kDictionaries)
    names += std::string(names.empty() ? "" : ", ") + entry.first;
  return make_error("unknown ArUco dictionary '" + name + "' (known: " + names + ")");
}

Intrinsics Intrinsics::scaled_to(cv::Size size) const {
  Intrinsics out = *this;
  out.camera_matrix = camera_matrix.clone();
  if (image_size.width <= 0 || image_size.height <= 0 || size == image_size) {
    out.image_size = size;
    return out;
  }
  const double sx = double(size.width) / image_size.width;
  const double sy = double(size.height) / image_size.height;
  // Pixel centres: x' + 0.5 = s (x + 0.5).
  out.camera_matrix.at<double>(0, 0) *= sx;
  out.camera_matrix.at<double>(1, 1) *= sy;
  out.camera_matrix.at<double>(0, 2) = (cx() + 0.5) * sx - 0.5;
  out.camera_matrix.at<double>(1, 2) = (cy() + 0.5) * sy - 0.5;
  out.image_size = size;
  return out;
}

}  // namespace raf::camera
