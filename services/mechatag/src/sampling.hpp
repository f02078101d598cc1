#pragma once
// Sub-pixel sampling of a CV_32F image, shared by the detector's stages
// (internal to the detector).

#include <algorithm>

#include <opencv2/core.hpp>

namespace raf::mechatag::detail {

// The grey level at a sub-pixel point (bilinear; the border replicated).
inline double sample_at(const cv::Mat& f32, double x, double y) {
  x = std::clamp(x, 0.0, f32.cols - 1.001);
  y = std::clamp(y, 0.0, f32.rows - 1.001);
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const double fx = x - x0, fy = y - y0;
  const float* r0 = f32.ptr<float>(y0);
  const float* r1 = f32.ptr<float>(y0 + 1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) +
         fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
}

}  // namespace raf::mechatag::detail
