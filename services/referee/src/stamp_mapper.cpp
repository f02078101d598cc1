#include "raf/referee/stamp_mapper.hpp"

#include <algorithm>
#include <cstdlib>

namespace raf::referee {

namespace {
// A stream's first frames are often its slowest (a cold start: the first
// render or full search, connections; a camera that restarts with another
// clock is both): the first few samples after the start or a re-anchoring
// lower the offset however much faster they come, and a re-anchoring before
// this many samples is the stream settling, not a step of the sender's clock.
constexpr std::uint64_t kWarmupSamples = 10;
constexpr std::uint64_t kStepsCountAfterSamples = 10;
}  // namespace

StampDecision StampMapper::observe(std::int64_t recv_ns, std::int64_t stamp_ns) {
  const std::int64_t delta = recv_ns - stamp_ns;
  if (!stats_.has_offset) return accept(recv_ns, stamp_ns);
  const std::int64_t residual = delta - stats_.offset_ns;  // > 0: later than the fastest path
  const bool future = residual < -settings_.future_tolerance_ns && since_anchor_ >= kWarmupSamples;
  const bool stale = residual > settings_.max_age_ns;
  if (!future && !stale) {
    StampDecision d = accept(recv_ns, stamp_ns);
    d.drop_held = drop_pending();  // a good sample after them: theirs were bad stamps
    return d;
  }
  StampDecision d;
  d.verdict = StampDecision::Verdict::Held;
  const bool agrees = !pending_.empty() && pending_future_ == future &&
                      std::llabs((pending_.front().recv_ns - pending_.front().stamp_ns) - delta) <=
                          settings_.jump_agreement_ns;
  if (!agrees) d.drop_held = drop_pending();
  pending_future_ = future;
  pending_.push_back({recv_ns, stamp_ns});
  stats_.held = pending_.size();
  const bool enough = static_cast<int>(pending_.size()) >= settings_.jump_samples &&
                      recv_ns - pending_.front().recv_ns >= settings_.jump_min_span_ns;
  if (enough) {
    auto confirmed = confirm_jump(recv_ns);
    confirmed.drop_held = d.drop_held;
    return confirmed;
  }
  return d;
}

StampDecision StampMapper::accept(std::int64_t recv_ns, std::int64_t stamp_ns) {
  const std::int64_t delta = recv_ns - stamp_ns;
  add_to_window(recv_ns, delta);
  StampDecision d;
  d.t_ns = std::min(recv_ns, stamp_ns + stats_.offset_ns);
  d.age_ns = recv_ns - d.t_ns;
  if (last_delta_ns_) {
    // RFC 3550: J += (|D| - J) / 16, D the change of transit time.
    const double change = static_cast<double>(std::llabs(delta - *last_delta_ns_));
    stats_.jitter_ns += (change - stats_.jitter_ns) / 16.0;
  }
  last_delta_ns_ = delta;
  stats_.last_age_ns = d.age_ns;
  ++stats_.accepted;
  ++since_anchor_;
  return d;
}

void StampMapper::add_to_window(std::int64_t recv_ns, std::int64_t delta_ns) {
  if (window_.empty() || recv_ns - window_.back().start_ns >= settings_.block_ns) {
    window_.push_back({recv_ns, delta_ns});
  } else {
    window_.back().min_delta_ns = std::min(window_.back().min_delta_ns, delta_ns);
  }
  // The newest block always stays, so an estimate is never lost.
  while (window_.size() > 1 && recv_ns - window_.front().start_ns > settings_.window_ns) {
    window_.pop_front();
  }
  std::int64_t offset = window_.front().min_delta_ns;
  for (const auto& b : window_) offset = std::min(offset, b.min_delta_ns);
  stats_.offset_ns = offset;
  stats_.has_offset = true;
}

std::size_t StampMapper::drop_pending() {
  const std::size_t n = pending_.size();
  (pending_future_ ? stats_.dropped_future : stats_.dropped_stale) += n;
  pending_.clear();
  stats_.held = 0;
  return n;
}

StampDecision StampMapper::confirm_jump(std::int64_t recv_ns) {
  std::int64_t offset = pending_.front().recv_ns - pending_.front().stamp_ns;
  for (const auto& p : pending_) offset = std::min(offset, p.recv_ns - p.stamp_ns);
  StampDecision d;
  const std::int64_t shift = offset - stats_.offset_ns;
  ++stats_.reanchors;
  if (std::llabs(shift) >= settings_.step_min_ns && stats_.accepted >= kStepsCountAfterSamples) {
    d.jump_ns = shift;
    stats_.last_jump_ns = shift;
    ++stats_.jumps;
  }
  window_.clear();
  window_.push_back({recv_ns, offset});
  since_anchor_ = 0;
  stats_.offset_ns = offset;
  last_delta_ns_.reset();
  // The held samples come first; the last one is this sample itself.
  const Pending self = pending_.back();
  pending_.pop_back();
  for (const auto& p : pending_) {
    const std::int64_t t = std::min(p.recv_ns, p.stamp_ns + offset);
    d.release_held_t_ns.push_back(t);
    ++stats_.accepted;
  }
  pending_.clear();
  stats_.held = 0;
  d.t_ns = std::min(self.recv_ns, self.stamp_ns + offset);
  d.age_ns = self.recv_ns - d.t_ns;
  stats_.last_age_ns = d.age_ns;
  last_delta_ns_ = self.recv_ns - self.stamp_ns;
  ++stats_.accepted;
  return d;
}

}  // namespace raf::referee
