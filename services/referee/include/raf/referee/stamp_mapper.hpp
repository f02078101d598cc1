// Another host's stamps in the referee's own time. A camera (or the clock)
// stamps what it sends with its own clock, which may be hours off, step by
// seconds when NTP wakes up, or drift. The referee never takes such a stamp
// as its time: it maps it through an offset estimated from the stream
// itself, the running minimum over a window of (receive time - stamp), i.e.
// the fastest path seen recently, so that the drift of either clock is
// followed. A sample that the offset places in the future (beyond a small
// tolerance) or older than a bound is not accepted and never moves time; a
// run of such samples that agree with one another means that the sender's
// clock stepped: the offset is re-anchored, a jump is counted, and the
// samples held meanwhile are released with their new times.
//
// Pure: receive times are passed in (the referee's monotonic time, or a
// replay's stand-in for it), nothing here reads a clock.
#pragma once

#include <cstdint>
#include <deque>
#include <optional>
#include <vector>

namespace raf::referee {

struct StampMapperSettings {
  // A sample mapped older than this at its receipt is stale.
  std::int64_t max_age_ns = 2'000'000'000;
  // A sample up to this far ahead of the fastest path is a faster path (it
  // lowers the offset); further ahead it is from the future.
  std::int64_t future_tolerance_ns = 100'000'000;
  // The running minimum spans this much receive time, in blocks.
  std::int64_t window_ns = 10'000'000'000;
  std::int64_t block_ns = 1'000'000'000;
  // This many consecutive rejected samples whose (receive - stamp) agree
  // within `jump_agreement_ns`, over at least `jump_min_span_ns` of receive
  // time, mean that the sender's clock stepped.
  int jump_samples = 5;
  std::int64_t jump_agreement_ns = 100'000'000;
  std::int64_t jump_min_span_ns = 200'000'000;
  // A re-anchoring smaller than this is a change of the path, not a step of
  // the clock: the first frames of a stream are often the slowest (a first
  // full search, connections), or a slow stretch of processing outlasted
  // the window; frames that then come consistently faster re-anchor too.
  std::int64_t step_min_ns = 1'000'000'000;
};

// What to do with one sample (and with those held before it).
struct StampDecision {
  enum class Verdict { Accepted, Held };
  Verdict verdict = Verdict::Accepted;
  std::int64_t t_ns = 0;    // the sample's time in the receiver's clock (when accepted)
  std::int64_t age_ns = 0;  // receive time - t_ns (>= 0)
  // Held samples now dropped (the oldest first): their stamps were wrong.
  std::size_t drop_held = 0;
  // Held samples now accepted, the oldest first (a clock step confirmed by
  // this sample, which comes after them).
  std::vector<std::int64_t> release_held_t_ns;
  std::optional<std::int64_t> jump_ns;  // a step of the sender's clock, when one was confirmed
};

struct StampStats {
  bool has_offset = false;
  std::int64_t offset_ns = 0;  // receive time - stamp on the fastest recent path
  double jitter_ns = 0;        // RFC 3550 interarrival jitter of accepted samples
  std::int64_t last_age_ns = 0;
  std::uint64_t accepted = 0;
  std::uint64_t dropped_future = 0;
  std::uint64_t dropped_stale = 0;
  std::uint64_t jumps = 0;                   // steps of the sender's clock (>= step_min_ns)
  std::optional<std::int64_t> last_jump_ns;  // the last one
  std::uint64_t reanchors = 0;               // every re-anchoring, steps or not
  std::size_t held = 0;
};

class StampMapper {
 public:
  explicit StampMapper(StampMapperSettings settings = {}) : settings_(settings) {}

  // One sample: received at `recv_ns` (receiver's clock), stamped `stamp_ns`
  // (sender's clock).
  StampDecision observe(std::int64_t recv_ns, std::int64_t stamp_ns);

  const StampStats& stats() const { return stats_; }
  const StampMapperSettings& settings() const { return settings_; }

 private:
  struct Block {
    std::int64_t start_ns;
    std::int64_t min_delta_ns;
  };
  struct Pending {
    std::int64_t recv_ns, stamp_ns;
  };

  StampDecision accept(std::int64_t recv_ns, std::int64_t stamp_ns);
  void add_to_window(std::int64_t recv_ns, std::int64_t delta_ns);
  std::size_t drop_pending();
  StampDecision confirm_jump(std::int64_t recv_ns);

  StampMapperSettings settings_;
  StampStats stats_;
  std::deque<Block> window_;
  std::vector<Pending> pending_;  // rejected samples that agree with one another
  bool pending_future_ = false;
  std::optional<std::int64_t> last_delta_ns_;  // of the last accepted sample, for the jitter
  std::uint64_t since_anchor_ = 0;             // samples accepted since the last (re)anchoring
};

}  // namespace raf::referee
