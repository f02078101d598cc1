// Carrying the trial's and the run's time over a restart.
//
// The state's anchors are monotonic times. Linux's CLOCK_MONOTONIC is
// system-wide, so after a restart on the same boot (same
// /proc/sys/kernel/random/boot_id) the journal's anchors are still valid and
// a wall-clock jump (NTP step, an operator's `date -s`) changes nothing.
// After a reboot the monotonic base is new: the downtime is measured with the
// wall clock between the last journal line and now, clamped to >= 0 (a wall
// clock that went backwards counts no downtime rather than giving time back),
// and the anchors are shifted into the new base.
#pragma once

#include <cstdint>
#include <string>

#include "raf/clock/clock.hpp"

namespace raf::clock {

// When a journal line was written (or now), in both clocks.
struct TimeAnchor {
  std::int64_t wall_ns = 0;
  std::int64_t mono_ns = 0;
  std::string boot_id;
};

struct Recovered {
  ClockState state;              // anchors valid in the current monotonic base
  std::int64_t downtime_ns = 0;  // time between the journal line and now
  bool same_boot = true;
  std::string note;  // what was done, e.g. a wall-clock jump noticed
};

Recovered recover(const ClockState& saved, const TimeAnchor& saved_at, const TimeAnchor& now);

}  // namespace raf::clock
