#include "raf/time_source.hpp"

#include <chrono>

namespace raf {

namespace {

class SystemTime final : public TimeSource {
 public:
  std::int64_t mono_ns() const override {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
  }
  std::int64_t wall_ns() const override {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
  }
};

}  // namespace

const TimeSource& system_time() {
  static const SystemTime instance;
  return instance;
}

}  // namespace raf
