// Integers from text given by people (command lines, source specs, JSON keys):
// std::from_chars on the whole text with a range, so that "99999999999" or
// "9x" is a clear error rather than std::stoi's uncaught exception.
#pragma once

#include <charconv>
#include <optional>
#include <string_view>

namespace raf {

// The whole of `text` as a decimal integer in [lo, hi], else nullopt.
inline std::optional<int> parse_int(std::string_view text, int lo, int hi) {
  int value = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (text.empty() || ec != std::errc() || ptr != end || value < lo || value > hi)
    return std::nullopt;
  return value;
}

}  // namespace raf
