// What the clock tells displays (the UDP datagram) and the referee (clock.run
// messages), built from the clock's state and the latest referee state.
#pragma once

#include <optional>
#include <string>

#include "raf/clock/clock.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/referee.hpp"

namespace raf::clock {

// The referee state describes the clock's current run (same run number, and
// the same trial when the referee reports one).
bool referee_matches(const ClockState& s, const proto::RefereeState& referee);

// The whole display state. Parts, score and best score come from the referee
// when it describes this run; otherwise the parts are the draw (colour of
// their type, state Unassigned) and the score 0.
proto::ClockState make_display_state(const Clock& clock, const ClockState& s,
                                     const std::optional<proto::RefereeState>& referee,
                                     std::int64_t now_mono_ns);

// The datagram's bytes; an error (never a datagram too large to arrive
// whole) when they and `reserve` more (a signature) would reach
// proto::kClockDatagramMaxBytes.
Result<std::string> encode_datagram(const proto::ClockState& state, std::size_t reserve = 0);

// A clock.run message for one event (or a "tick" when event is nullopt); the
// draw rides on run_started and on ticks while a run is active.
proto::ClockRun make_run_message(const Clock& clock, const ClockState& s,
                                 const std::optional<ClockEvent>& event, std::int64_t now_mono_ns);

// The rules' colour of a part type ("R" -> "Red"); Blue for a type the rules lack.
std::string color_of_type(const Rules& rules, const std::string& type);

}  // namespace raf::clock
