// A calibrated pinhole camera with OpenCV's distortion model.
#pragma once

#include <opencv2/core.hpp>

namespace raf::camera {

struct Intrinsics {
  cv::Mat camera_matrix = cv::Mat::eye(3, 3, CV_64F);  // 3x3 CV_64F
  cv::Mat dist_coeffs = cv::Mat::zeros(1, 5, CV_64F);  // 1xN CV_64F
  cv::Size image_size;
  double rms = 0;  // calibration RMS reprojection error, px (0: unknown)

  double fx() const { return camera_matrix.at<double>(0, 0); }
  double fy() const { return camera_matrix.at<double>(1, 1); }
  double cx() const { return camera_matrix.at<double>(0, 2); }
  double cy() const { return camera_matrix.at<double>(1, 2); }

  // The same camera at another resolution of the same sensor (binning or a
  // scaled calibration): focal lengths and centre scale, distortion does not.
  Intrinsics scaled_to(cv::Size size) const;
};

}  // namespace raf::camera
