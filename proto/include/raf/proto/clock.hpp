// raf.clock.state/1 (the UDP display datagram) and raf.clock.run/1 (topic
// "clock.run": run lifecycle and the part draw), published by raf-clock.
#pragma once

#include <vector>

#include "raf/proto/codec.hpp"
#include "raf/rules.hpp"

namespace raf::proto {

// Kept short: the whole display state must fit one datagram under 1400 bytes.
inline constexpr std::size_t kClockDatagramMaxBytes = 1400;

struct DisplayPart {
  int id = 0;
  std::string color;  // "Red", "Green", "Blue", "White"
  std::string state;  // "Unassigned", "OnField", "OnProcess", "Done"
  std::optional<double> arrival_s;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(DisplayPart, id, color, state, arrival_s)

struct ClockState {
  static inline const SchemaId kSchema{"raf.clock.state", 1};
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  int round = 1;
  int run = 0;
  bool trial_active = false;
  bool run_active = false;
  double trial_left_s = 0;
  double run_time_s = 0;
  int score = 0;
  int best_score = 0;
  std::string incoming;  // IWP letters, e.g. "BGGR"
  std::vector<DisplayPart> parts;
  std::string team;        // optional: the trial's team id
  bool rehearsal = false;  // optional: a fixed seed or draw, the draws are not secret
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(ClockState, seq, stamp_ns, round, run, trial_active,
                                                run_active, trial_left_s, run_time_s, score,
                                                best_score, incoming, parts, team, rehearsal)

// The domain's one DrawnPart (raf/rules.hpp) is also its wire form.
using DrawnPart = raf::DrawnPart;

struct ClockRun {
  static inline const SchemaId kSchema{"raf.clock.run", 1};
  static inline const std::string kTopic = "clock.run";
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  // The clock's own monotonic time of the event (of the message, for a
  // tick): a time base of its own, only differences mean anything. With
  // run_time_s it lets a receiver follow the run without trusting the
  // clock host's wall clock. Optional (0: absent).
  std::int64_t mono_ns = 0;
  // "trial_started", "trial_stopped", "run_started", "run_stopped", "round_set", "tick"
  std::string event;
  std::int64_t trial_id = 0;
  int round = 1;
  int run = 0;
  double trial_elapsed_s = 0;
  double run_time_s = 0;
  std::vector<DrawnPart> draw;  // on run_started
  // Optional: why a lifecycle event happened ("operator", "time_up"); absent on ticks.
  std::optional<std::string> reason;
  // Optional: the trial's team, its draw seed (decimal: 64 bits are not
  // exact as a JSON number) and whether the seed or draw was fixed.
  std::string team;
  std::string draw_seed;
  bool rehearsal = false;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(ClockRun, seq, stamp_ns, mono_ns, event, trial_id,
                                                round, run, trial_elapsed_s, run_time_s, draw,
                                                reason, team, draw_seed, rehearsal)

}  // namespace raf::proto
