#include "raf/clock/recovery.hpp"

#include <cmath>
#include <cstdio>

namespace raf::clock {

namespace {
constexpr std::int64_t kJumpNoticeNs = 1'000'000'000;  // 1 s of disagreement

std::string seconds(std::int64_t ns) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f s", static_cast<double>(ns) / 1e9);
  return buf;
}
}  // namespace

Recovered recover(const ClockState& saved, const TimeAnchor& saved_at, const TimeAnchor& now) {
  Recovered r;
  const std::int64_t wall_gap = now.wall_ns - saved_at.wall_ns;
  r.same_boot = !saved_at.boot_id.empty() && saved_at.boot_id == now.boot_id;
  if (r.same_boot) {
    r.state = saved;
    r.downtime_ns = now.mono_ns - saved_at.mono_ns;
    const std::int64_t jump = wall_gap - r.downtime_ns;
    if (std::llabs(jump) > kJumpNoticeNs)
      r.note = "the wall clock moved " + seconds(jump) +
               " against the monotonic clock since the journal line; ignored (same boot, "
               "monotonic time is used)";
    else
      r.note = "same boot: monotonic anchors kept";
    return r;
  }
  r.downtime_ns = wall_gap > 0 ? wall_gap : 0;
  r.note = "new boot: downtime " + seconds(r.downtime_ns) + " from the wall clock";
  if (wall_gap < 0)
    r.note += " (the wall clock is " + seconds(-wall_gap) +
              " behind the journal line: counted as no downtime)";
  // The saved line's monotonic instant corresponds to now - downtime in the new base.
  r.state = rebase(saved, (now.mono_ns - r.downtime_ns) - saved_at.mono_ns);
  return r;
}

}  // namespace raf::clock
