#include "raf/clock/display_state.hpp"

#include <algorithm>
#include <cmath>

namespace raf::clock {

namespace {

// Tenths of a second are all a display shows; shorter numbers keep the datagram small.
double tenths(double s) {
  return std::round(s * 10.0) / 10.0;
}

int best_score_of(const proto::RefereeState& r, int round) {
  int best = r.score;
  for (const auto& b : r.best_runs)
    if (b.round == round) best = std::max(best, b.score);
  return best;
}

}  // namespace

std::string color_of_type(const Rules& rules, const std::string& type) {
  const PartType* t = rules.type(type);
  return t ? t->color : "Blue";
}

bool referee_matches(const ClockState& s, const proto::RefereeState& referee) {
  if (referee.run != s.run) return false;
  return referee.trial_id == 0 || referee.trial_id == s.trial_id;
}

proto::ClockState make_display_state(const Clock& clock, const ClockState& s,
                                     const std::optional<proto::RefereeState>& referee,
                                     std::int64_t now_mono_ns) {
  proto::ClockState d;
  d.round = s.round;
  d.run = s.run;
  d.trial_active = s.trial_active;
  d.run_active = s.run_active;
  d.trial_left_s = tenths(clock.trial_left_s(s, now_mono_ns));
  d.run_time_s = tenths(clock.run_time_s(s, now_mono_ns));
  d.incoming = Clock::incoming_letters(s);
  d.team = s.team;
  d.rehearsal = s.rehearsal || clock.config().fixed_seed || !clock.config().fixed_draw.empty();
  if (referee && referee_matches(s, *referee) && !referee->parts.empty()) {
    d.score = referee->score;
    d.best_score = best_score_of(*referee, s.round);
    for (const auto& p : referee->parts) {
      if (d.parts.size() == 8) break;  // the schema's (and the datagram's) limit
      std::optional<double> arrival;
      if (p.arrival_s) arrival = tenths(*p.arrival_s);
      d.parts.push_back({p.id, p.color, p.state, arrival});
    }
  } else {
    for (const auto& p : s.draw)
      d.parts.push_back({p.id, color_of_type(clock.config().rules, p.type), "Unassigned", {}});
  }
  return d;
}

Result<std::string> encode_datagram(const proto::ClockState& state, std::size_t reserve) {
  std::string bytes = proto::encode(state);
  if (bytes.size() + reserve >= proto::kClockDatagramMaxBytes)
    return make_error("clock datagram of " + std::to_string(bytes.size() + reserve) +
                      " bytes reaches the limit of " +
                      std::to_string(proto::kClockDatagramMaxBytes));
  return bytes;
}

proto::ClockRun make_run_message(const Clock& clock, const ClockState& s,
                                 const std::optional<ClockEvent>& event, std::int64_t now_mono_ns) {
  const std::int64_t at = event ? event->at_ns : now_mono_ns;
  proto::ClockRun m;
  m.event = event ? to_string(event->kind) : "tick";
  // The clock's own time of the event: receivers map it into theirs (its
  // wall stamp is another host's clock to them).
  m.mono_ns = at;
  m.trial_id = s.trial_id;
  m.round = s.round;
  m.run = s.run;
  m.trial_elapsed_s = clock.trial_elapsed_s(s, at);
  m.run_time_s = clock.run_time_s(s, at);
  if (event) m.reason = event->reason;
  // The draw goes with run_started, and with every tick during a run so that
  // a subscriber that joins late learns it within a second.
  const bool carries_draw = event ? event->kind == EventKind::RunStarted : s.run_active;
  if (carries_draw) m.draw = s.draw;
  m.team = s.team;
  if (s.trial_id > 0) {
    m.draw_seed = std::to_string(s.trial_seed);
    m.rehearsal = s.rehearsal;
  }
  return m;
}

}  // namespace raf::clock
