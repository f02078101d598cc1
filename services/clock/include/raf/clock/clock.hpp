// The clock as a pure state machine: apply(state, change, now) -> state and
// events. Time is passed in as monotonic nanoseconds; nothing here reads a
// clock, a socket or a file, so tests and the journal's recovery control
// time exactly.
//
// The trial totaliser runs from start_trial until stop_trial or until the
// trial's duration is used up (a Tick notices that); it keeps running between
// runs (repairs). Each run has its own counter. A run start draws the part
// types of the incoming warehouse; a new run (a restart) draws again.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "raf/clock/config.hpp"

namespace raf::clock {

using raf::DrawnPart;

struct ClockState {
  std::int64_t trial_id = 0;  // 0: no trial yet; +1 at every start_trial
  int round = 1;
  bool trial_active = false;
  std::int64_t trial_started_ns = 0;      // monotonic, valid while trial_active
  std::int64_t trial_elapsed_end_ns = 0;  // the trial's elapsed time once stopped
  bool trial_expired = false;             // stopped because its time was used up
  int run = 0;                            // runs started in this trial
  bool run_active = false;
  std::int64_t run_started_ns = 0;                // monotonic, valid while run_active
  std::int64_t run_time_end_ns = 0;               // the last run's time once stopped
  std::optional<std::int64_t> last_run_start_ns;  // for the spacing rule
  std::vector<DrawnPart> draw;                    // the current (or last) run's draw
  std::string team;                               // the trial's team ("": none given)
  std::uint64_t trial_seed = 0;                   // the trial's draw seed
  bool rehearsal = false;                         // a fixed seed or a fixed draw
};

// Operator changes, and the Tick that ends a trial whose time is up.
struct StartTrial {
  std::optional<int> round;              // start the trial in this round
  std::optional<std::int64_t> trial_id;  // operator's numbering; must be after the last one
  std::string team = {};                 // a teams.json id ("": none)
  // The trial's draw seed, from the OS's random source (the service reads
  // it); ignored with a fixed seed.
  std::optional<std::uint64_t> seed = std::nullopt;
};
struct StopTrial {};
struct StartRun {
  std::optional<int> round;  // a check: must be the trial's round
};
struct StopRun {};
struct SetRound {
  int round = 1;
};
struct NextRound {};
struct Tick {};
using Change = std::variant<StartTrial, StopTrial, StartRun, StopRun, SetRound, NextRound, Tick>;

// The change's name as in the command socket ("start_trial", ..., "tick").
std::string change_name(const Change& change);

enum class EventKind { TrialStarted, TrialStopped, RunStarted, RunStopped, RoundSet };
const char* to_string(EventKind kind);  // "trial_started", ... (the clock.run event names)

struct ClockEvent {
  EventKind kind = EventKind::TrialStarted;
  std::int64_t at_ns = 0;  // monotonic time it happened (a time-up stop: the exact end)
  std::string reason;      // "operator", "time_up"
};

struct Outcome {
  ClockState state;  // unchanged when error is set
  std::vector<ClockEvent> events;
  std::optional<std::string> error;  // why the change was refused
  bool changed() const { return !events.empty(); }
};

class Clock {
 public:
  explicit Clock(ClockConfig config) : config_(std::move(config)) {}
  const ClockConfig& config() const { return config_; }

  // The one transition function. A refused change returns the state as it
  // was and an error a user can act on.
  Outcome apply(const ClockState& state, const Change& change, std::int64_t now_ns) const;

  // Time queries (seconds); clamped to [0, trial duration].
  double trial_elapsed_s(const ClockState& s, std::int64_t now_ns) const;
  double trial_left_s(const ClockState& s, std::int64_t now_ns) const;
  double run_time_s(const ClockState& s, std::int64_t now_ns) const;

  // The incoming warehouse letters of the current draw, e.g. "BGGR" ("" before any run).
  static std::string incoming_letters(const ClockState& s);

  // The draw of one run: reproducible from (seed, trial, round, run), and
  // valid for the round's rule (allowed types only, every required type present).
  std::vector<DrawnPart> draw(std::int64_t trial_id, int round, int run) const;
  // The same from a trial's own seed (what start_run uses).
  std::vector<DrawnPart> draw(std::uint64_t seed, std::int64_t trial_id, int round, int run) const;

 private:
  std::int64_t trial_duration_ns() const;
  std::int64_t trial_elapsed_ns(const ClockState& s, std::int64_t now_ns) const;
  Outcome start_trial(const ClockState& s, const StartTrial& c, std::int64_t now) const;
  std::optional<std::string> round_error(int round) const;
  Outcome stop_trial(const ClockState& s, std::int64_t now, const std::string& reason) const;
  Outcome start_run(const ClockState& s, const StartRun& c, std::int64_t now) const;
  Outcome stop_run(const ClockState& s, std::int64_t now) const;
  Outcome set_round(const ClockState& s, int round, std::int64_t now) const;
  Outcome tick(const ClockState& s, std::int64_t now) const;

  ClockConfig config_;
};

// Shifts every monotonic anchor of a state by `delta_ns` (journal recovery
// into a new monotonic time base).
ClockState rebase(const ClockState& s, std::int64_t delta_ns);

// JSON form of the state (for the journal); from_json fails with a key path.
Json state_to_json(const ClockState& s);
Result<ClockState> state_from_json(const Json& j);

}  // namespace raf::clock
