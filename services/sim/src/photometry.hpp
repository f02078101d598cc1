// The camera's photometric effects applied to a rendered frame (internal):
// exposure, uneven light and vignetting, defocus and motion blur, shot and
// read noise, gamma, JPEG. Deterministic from (seed, frame).
#pragma once

#include <cstdint>
#include <mutex>
#include <opencv2/core.hpp>
#include <vector>

#include "scenario_impl.hpp"

namespace raf::sim {

class PhotometryPipeline {
 public:
  void apply(cv::Mat& bgr8, const Photometry& p, std::uint64_t seed, std::int64_t frame);

 private:
  const cv::Mat& light_map(cv::Size size, const Photometry& p);
  const std::vector<float>& noise_pool(std::uint64_t seed);

  std::mutex mutex_;
  cv::Mat light_;  // CV_32F gain per pixel
  cv::Size light_size_;
  double light_params_[4] = {-1, -1, -1, -1};
  std::vector<float> pool_;
  std::uint64_t pool_seed_ = 0;
  bool pool_ready_ = false;
};

// A 64-bit mix of a few integers (SplitMix64), for per-row random streams.
std::uint64_t mix64(std::uint64_t x);

}  // namespace raf::sim
