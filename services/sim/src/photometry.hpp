// The camera's photometric effects applied to a rendered frame (internal):
// defocus and motion blur, exposure, uneven light and vignetting, shot and
// read noise, gamma, JPEG. Deterministic from (seed, frame): the output is a
// pure function of the clean frame, the settings, the seed and the frame.
#pragma once

#include <cstdint>
#include <mutex>
#include <opencv2/core.hpp>
#include <vector>

#include "scenario_impl.hpp"

namespace raf::sim {

class PhotometryPipeline {
 public:
  // `changed`: where `clean` differs from the clean frame of the previous
  // call (null: anywhere). With it the blurred frame is updated only there;
  // the result is the same bytes either way.
  cv::Mat apply(const cv::Mat& clean, const Photometry& p, std::uint64_t seed, std::int64_t frame,
                const std::vector<cv::Rect>* changed = nullptr);

 private:
  const cv::Mat& blurred(const cv::Mat& clean, const Photometry& p,
                         const std::vector<cv::Rect>* changed);
  const std::vector<std::int16_t>& noise_pool(std::uint64_t seed);

  std::mutex mutex_;
  cv::Mat blurred_;  // the last clean frame after defocus (8 bits, as OpenCV's filters give it)
  double blurred_sigma_ = -1;
  std::vector<std::int16_t> pool_;  // standard normal values * kNoiseScale
  std::uint64_t pool_seed_ = 0;
  bool pool_ready_ = false;
};

// A 64-bit mix of a few integers (SplitMix64), for per-row random streams.
std::uint64_t mix64(std::uint64_t x);

}  // namespace raf::sim
