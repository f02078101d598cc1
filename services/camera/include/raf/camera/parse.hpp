// Numbers from the command line and source specs: std::from_chars on the
// whole text with a range, so that "99999999999" or "9x" is a clear error
// rather than std::stoi's uncaught exception.
#pragma once

#include <charconv>
#include <opencv2/core/types.hpp>
#include <optional>
#include <string_view>

namespace raf::camera {

// The whole of `text` as a decimal integer in [lo, hi], else nullopt.
inline std::optional<int> parse_int(std::string_view text, int lo, int hi) {
  int value = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (text.empty() || ec != std::errc() || ptr != end || value < lo || value > hi)
    return std::nullopt;
  return value;
}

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
