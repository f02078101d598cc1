// Camera intrinsics from views of a chessboard (Zhang) or a ChArUco board,
// with per-view reprojection errors and rejection of the views that do not
// fit the others (a blurred or mis-detected view drags the whole solution).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "raf/intrinsics_cv.hpp"
#include "raf/result.hpp"

namespace raf::camera {

enum class Pattern { Chessboard, Charuco };

struct CalibrationSettings {
  Pattern pattern = Pattern::Chessboard;
  int cols = 9, rows = 6;  // chessboard: inner corners; ChArUco: squares
  double square_mm = 25;
  double marker_mm = 0;                     // ChArUco only
  std::string dictionary = "DICT_6X6_250";  // ChArUco only
  // A view is rejected when its RMS error is above both reject_factor times
  // the median of the views and reject_min_px; one at a time, worst first,
  // while at least min_views remain.
  double reject_factor = 2.5;
  double reject_min_px = 0.5;
  int min_views = 4;
  int min_charuco_corners = 8;
};

struct CalibrationView {
  std::string name;
  std::vector<cv::Point3f> object_mm;
  std::vector<cv::Point2f> image_px;
};

// The pattern's corners in one image; an error says why not (not found, too few).
Result<CalibrationView> detect_calibration_view(const cv::Mat& image, const std::string& name,
                                                const CalibrationSettings& settings);

struct ViewError {
  std::string name;
  double rms_px = 0;
  bool used = true;
  // The detected corners and, for each, the final model's reprojection minus
  // the detection (px): the residual field of the calibration report.
  std::vector<cv::Point2f> image_px;
  std::vector<cv::Point2f> residual_px;
};

// One intrinsic parameter and its standard deviation, as
// cv::calibrateCameraExtended estimates it (fx, fy, cx, cy, k1, k2, p1, p2, k3).
struct ParameterStd {
  std::string name;
  double value = 0;
  double std_dev = 0;
};

struct CalibrationResult {
  Intrinsics intrinsics;
  std::vector<ViewError> views;       // every detected view, its error in the final model
  std::vector<std::string> rejected;  // in the order they were rejected
  int views_used = 0;
  std::vector<ParameterStd> parameters;
};

Result<CalibrationResult> calibrate(const std::vector<CalibrationView>& views, cv::Size image_size,
                                    const CalibrationSettings& settings);

}  // namespace raf::camera
