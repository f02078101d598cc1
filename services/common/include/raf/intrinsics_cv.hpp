// OpenCV's matrices of the one camera model (raf/intrinsics.hpp).
#pragma once

#include <opencv2/core.hpp>

#include "raf/intrinsics.hpp"

namespace raf {

inline cv::Size image_size(const Intrinsics& k) {
  return {k.width, k.height};
}

inline cv::Matx33d camera_matrix(const Intrinsics& k) {
  return {k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1};
}

// 1 x N CV_64F, N >= 5 (zeros when the model has no distortion): what
// cv::projectPoints, cv::solvePnP and cv::undistortPoints take.
inline cv::Mat dist_coeffs(const Intrinsics& k) {
  cv::Mat d = cv::Mat::zeros(1, std::max<int>(5, int(k.dist.size())), CV_64F);
  for (std::size_t i = 0; i < k.dist.size(); ++i) d.at<double>(int(i)) = k.dist[i];
  return d;
}

// From OpenCV's matrices (a calibration, a YAML file): any depth, any shape
// of distortion vector.
inline Intrinsics intrinsics_from(const cv::Mat& camera_matrix, const cv::Mat& dist_coeffs,
                                  cv::Size size, double rms = 0) {
  cv::Mat m, d;
  camera_matrix.convertTo(m, CV_64F);
  dist_coeffs.convertTo(d, CV_64F);
  Intrinsics k;
  k.width = size.width;
  k.height = size.height;
  k.fx = m.at<double>(0, 0);
  k.fy = m.at<double>(1, 1);
  k.cx = m.at<double>(0, 2);
  k.cy = m.at<double>(1, 2);
  if (!d.empty()) {
    d = d.reshape(1, 1);
    k.dist.assign(d.begin<double>(), d.end<double>());
  }
  k.rms = rms;
  return k;
}

// From a 3x3 camera matrix (size unknown: 0 x 0), no distortion.
inline Intrinsics intrinsics_from(const cv::Matx33d& camera_matrix) {
  return intrinsics_from(cv::Mat(camera_matrix), cv::Mat(), {});
}

}  // namespace raf
