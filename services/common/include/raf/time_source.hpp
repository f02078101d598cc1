// Where a service's time comes from. Libraries never read a clock: they take
// times as arguments. Services hold a TimeSource, the system's in
// production and a ManualTime in tests, which then control time exactly
// and wait on events instead of sleeping.
#pragma once

#include <atomic>
#include <cstdint>

namespace raf {

class TimeSource {
 public:
  virtual ~TimeSource() = default;
  // Steady time since an arbitrary start: for durations and the service's own time.
  virtual std::int64_t mono_ns() const = 0;
  // Unix time: for stamps that people and other hosts read.
  virtual std::int64_t wall_ns() const = 0;
};

// The system's clocks (steady_clock, system_clock).
const TimeSource& system_time();

// Time that moves only when told to; safe to read from another thread.
class ManualTime final : public TimeSource {
 public:
  explicit ManualTime(std::int64_t mono_ns = 1'000'000'000,
                      std::int64_t wall_ns = 1'765'000'000'000'000'000)
      : mono_(mono_ns), wall_(wall_ns) {}
  std::int64_t mono_ns() const override { return mono_.load(); }
  std::int64_t wall_ns() const override { return wall_.load(); }
  void advance(std::int64_t ns) {
    mono_ += ns;
    wall_ += ns;
  }
  // A step of the wall clock alone (NTP, an operator): steady time is unmoved.
  void step_wall(std::int64_t ns) { wall_ += ns; }

 private:
  std::atomic<std::int64_t> mono_;
  std::atomic<std::int64_t> wall_;
};

}  // namespace raf
