// Sizes from the command line and source specs, on raf::parse_int.
#pragma once

#include <opencv2/core/types.hpp>
#include <optional>
#include <string_view>

#include "raf/parse.hpp"

namespace raf::camera {

using raf::parse_int;

// "WxH" (or "WXH") with each side in [lo, hi], else nullopt.
inline std::optional<cv::Size> parse_size(std::string_view text, int lo, int hi) {
  const auto x = text.find_first_of("xX");
  if (x == std::string_view::npos) return std::nullopt;
  const auto w = parse_int(text.substr(0, x), lo, hi);
  const auto h = parse_int(text.substr(x + 1), lo, hi);
  if (!w || !h) return std::nullopt;
  return cv::Size(*w, *h);
}

}  // namespace raf::camera
