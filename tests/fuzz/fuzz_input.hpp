// Reads structured values off a fuzzer's byte string, front to back; once the
// bytes run out every read returns its smallest value, so any input is valid.
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

namespace raf::fuzz {

class Input {
 public:
  Input(const std::uint8_t* data, std::size_t size)
      : bytes_(reinterpret_cast<const char*>(data), size) {}

  std::uint8_t byte() {
    if (bytes_.empty()) return 0;
    const auto b = static_cast<std::uint8_t>(bytes_.front());
    bytes_.remove_prefix(1);
    return b;
  }
  std::uint16_t u16() { return static_cast<std::uint16_t>(byte() | (byte() << 8)); }
  // An integer in [lo, hi].
  int in_range(int lo, int hi) { return lo + u16() % (hi - lo + 1); }
  // A string of at most `max` bytes, its length from the input.
  std::string_view text(std::size_t max) {
    const std::size_t n = std::min<std::size_t>(byte() % (max + 1), bytes_.size());
    auto s = bytes_.substr(0, n);
    bytes_.remove_prefix(n);
    return s;
  }
  std::string_view rest() {
    auto s = bytes_;
    bytes_ = {};
    return s;
  }
  bool empty() const { return bytes_.empty(); }

 private:
  std::string_view bytes_;
};

// A broken property: say which and stop, so the fuzzer keeps the input and the
// corpus replay fails.
[[noreturn]] inline void broken(const char* what) {
  std::fprintf(stderr, "fuzz property broken: %s\n", what);
  std::abort();
}

}  // namespace raf::fuzz
