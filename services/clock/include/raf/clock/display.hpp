// raf-clock-display's logic, without sockets or a terminal: which datagram
// to believe, how the time moves between datagrams, and how it is drawn
// (large digits with ANSI colours, or plain text lines for scripts and tests).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "raf/proto/clock.hpp"
#include "raf/signing.hpp"

namespace raf::clock {

// Keeps the newest datagram: a higher seq, or a newer stamp (the clock
// restarted and counts from 1 again). Counts what it dropped and the gaps.
// What it holds cannot pin it: when for `resync_ns` every datagram offered
// was older than the one held (a clock restarted with its host's clock set
// back, or a datagram from the future), the next one is taken as it comes.
class DatagramFilter {
 public:
  explicit DatagramFilter(std::int64_t resync_ns = 1'000'000'000) : resync_ns_(resync_ns) {}
  // True when `d` is newer than what is held (and is then held); `now_ns`
  // is the receiver's monotonic time.
  bool offer(const proto::ClockState& d, std::int64_t now_ns);
  bool offer(const proto::ClockState& d) { return offer(d, 0); }
  const std::optional<proto::ClockState>& latest() const { return latest_; }
  std::uint64_t accepted() const { return accepted_; }
  std::uint64_t stale() const { return stale_; }
  std::uint64_t missing() const { return missing_; }  // seq numbers never seen
  std::uint64_t resyncs() const { return resyncs_; }

 private:
  std::int64_t resync_ns_;
  std::optional<proto::ClockState> latest_;
  std::optional<std::int64_t> stale_since_ns_;  // first refusal since the last take
  std::uint64_t accepted_ = 0, stale_ = 0, missing_ = 0, resyncs_ = 0;
};

// A received display datagram: its signature checked with `key` (nullopt:
// insecure, unsigned datagrams are taken), then decoded. An error says why
// it was dropped: unsigned, a bad signature, or what did not decode.
Result<proto::ClockState> read_display_datagram(std::string_view bytes,
                                                const std::optional<VerifyKey>& key);

struct DisplayView {
  std::optional<proto::ClockState> state;  // nullopt: nothing received yet
  bool signal = false;                     // a datagram within the silence limit
  double trial_left_s = 0;                 // extrapolated to now
  double run_time_s = 0;
};

// The view `age_s` after `latest` arrived: the times move on while the trial
// (run) is active; no signal after `silence_s` without a datagram.
DisplayView make_view(const std::optional<proto::ClockState>& latest, double age_s,
                      double silence_s = 2.0);

// "09:59" from seconds (rounded up, so a display shows 10:00 at the start and
// 00:00 only when the time is up).
std::string mm_ss(double seconds);

// Text lines "key: value" (see the README); the first is "signal: ok" or
// "signal: no signal".
std::vector<std::string> render_plain(const DisplayView& v);

// The full screen: large digits, round, run, score, the parts grid; ANSI
// colours when `color`; `width` columns.
std::string render_terminal(const DisplayView& v, bool color, int width = 80);

// Five rows of a large-digit font for "0-9 : .".
std::vector<std::string> big_text(const std::string& text);

}  // namespace raf::clock
