// The referee's rules engine: a pure function from (state, change) to a new
// state and the events it caused. No sockets, files or clock reads: time
// comes in with each change, always in the referee's own time (a camera's
// capture stamp or the clock's message already mapped into it, see
// stamp_mapper.hpp), so tests and replays control it exactly.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "raf/field.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/referee.hpp"
#include "raf/rules.hpp"

namespace raf::referee {

using Json = nlohmann::json;
using raf::PartType;
using raf::Rules;
using raf::TieBreak;

// ---- Changes: everything that can happen to a match ---------------------

struct SeenPart {
  int id = 0;
  double x_mm = 0, y_mm = 0;  // smoothed centre in the field frame
  bool operator==(const SeenPart&) const = default;
};
// One camera frame (invalid part observations already left out).
struct DetectionsFrame {
  static constexpr std::string_view kKind = "detections";  // in the journal and on the wire
  std::int64_t t_ns = 0;                                   // capture time, in the referee's time
  std::vector<SeenPart> parts;
  std::optional<double> reprojection_error_px;
  std::string camera_id = {};  // which frame it was: the camera's numbering
  std::int64_t frame = 0;
  bool operator==(const DetectionsFrame&) const = default;
};
struct TrialStarted {
  static constexpr std::string_view kKind = "trial_started";  // in the journal and on the wire
  std::int64_t t_ns = 0;
  std::int64_t trial_id = 0;  // 0: the next one
  int round = 1;
  std::string team = {};  // the team whose trial it is (teams.json id; "": none given)
  bool operator==(const TrialStarted&) const = default;
};
struct TrialStopped {
  static constexpr std::string_view kKind = "trial_stopped";  // in the journal and on the wire
  std::int64_t t_ns = 0;
  bool operator==(const TrialStopped&) const = default;
};
struct RunStarted {
  static constexpr std::string_view kKind = "run_started";  // in the journal and on the wire
  std::int64_t t_ns = 0;
  std::int64_t trial_id = 0;  // 0: the current trial
  int round = 1;
  int run = 0;  // 0: the next one
  std::vector<proto::DrawnPart> draw;
  // The trial's team, when the run starts a trial the referee did not see start.
  std::string team = {};
  // Where the draw came from, kept for the audit: the clock's seed of the
  // trial, and whether it was a fixed seed (a rehearsal, not a real draw).
  std::optional<std::uint64_t> draw_seed = std::nullopt;
  bool rehearsal = false;
  bool operator==(const RunStarted&) const = default;
};
struct RunStopped {
  static constexpr std::string_view kKind = "run_stopped";  // in the journal and on the wire
  std::int64_t t_ns = 0;
  std::optional<double> run_time_s = std::nullopt;  // the clock's, when the clock sent it
  bool operator==(const RunStopped&) const = default;
};
struct RoundSet {
  static constexpr std::string_view kKind = "round_set";  // in the journal and on the wire
  std::int64_t t_ns = 0;
  int round = 1;
  bool operator==(const RoundSet&) const = default;
};
// An operator's +1/-1, audited by its reason and who sent it.
struct ManualScore {
  static constexpr std::string_view kKind = "manual_score";  // in the journal and on the wire
  std::int64_t t_ns = 0;
  int delta = 0;
  std::string reason;
  std::string by;
  bool operator==(const ManualScore&) const = default;
};
// Parts back to Unassigned and the score to 0, the run goes on.
struct ResetRun {
  static constexpr std::string_view kKind = "reset_run";  // in the journal and on the wire
  std::int64_t t_ns = 0;
  std::string by;
  bool operator==(const ResetRun&) const = default;
};
// Time passes (machine delays end even when no frame arrives). A clock's
// tick during the run also says its run time at t_ns: the run's start
// follows it when they disagree (one source of run time).
struct Tick {
  static constexpr std::string_view kKind = "tick";  // in the journal and on the wire
  std::int64_t t_ns = 0;
  std::optional<double> run_time_s = std::nullopt;
  bool operator==(const Tick&) const = default;
};

using ChangeBody = std::variant<DetectionsFrame, TrialStarted, TrialStopped, RunStarted, RunStopped,
                                RoundSet, ManualScore, ResetRun, Tick>;

struct Change {
  std::string origin;  // "camera", "clock", "operator", "timer", "replay"
  ChangeBody body;
};

std::string change_kind(const Change& change);  // the change's kKind: "detections", ...
std::int64_t change_time_ns(const Change& change);

// ---- State ----------------------------------------------------------------

enum class PartStatus { Unassigned, OnField, OnProcess, Done };
const char* to_string(PartStatus status);

struct Part {
  int id = 0;
  int slot = 0;
  std::string initial_type;  // what the draw gave
  std::string type;          // current type
  PartStatus status = PartStatus::Unassigned;
  std::optional<double> x_mm, y_mm;
  std::string zone;         // zone the centre is in now ("" when none)
  std::string placed_zone;  // zone where it was last counted as placed
  // Dwell tracking: where the part came to rest, and since when.
  double rest_x_mm = 0, rest_y_mm = 0;
  std::int64_t rest_since_ns = 0;
  bool resting = false;
  std::string machine;  // while OnProcess
  std::int64_t ready_at_ns = 0;
  std::vector<std::string> scored_stages;  // "A", "B", "out": one point each, at most once
  std::optional<double> arrival_s;
  int points = 0;
  bool operator==(const Part&) const = default;
};

struct RunRecord {
  std::int64_t trial_id = 0;
  std::string team = {};  // the trial's team ("": none given)
  int round = 1;
  int run = 0;
  int score = 0;
  int delivered = 0;
  double time_s = 0;
  std::int64_t started_ns = 0;
  std::int64_t stopped_ns = 0;
  bool operator==(const RunRecord&) const = default;
};
// Higher score, then the rules' tie-break in order (rules.json "tie_break").
bool better_run(const RunRecord& a, const RunRecord& b, const std::vector<TieBreak>& tie_break);

struct State {
  int round = 1;
  std::int64_t trial_id = 0;
  bool trial_active = false;
  std::int64_t trial_started_ns = 0;
  std::string team;  // the current (or last) trial's team
  int run = 0;
  bool run_active = false;
  std::int64_t run_started_ns = 0;
  std::int64_t run_stopped_ns = 0;
  std::int64_t last_run_start_ns = 0;  // in this trial, for the start spacing
  std::int64_t now_ns = 0;             // latest time seen (never goes back)
  int manual_adjustment = 0;
  std::vector<Part> parts;
  std::optional<RunRecord> last_run;  // the last finished run
  std::vector<RunRecord> best_runs;   // best per round, sorted by round
  std::optional<double> reprojection_error_px;
  std::optional<proto::FrameRef> last_frame;  // the camera's numbering, not a time
  std::uint64_t journal_seq = 0;              // set by the journal, not by apply()
  bool operator==(const State&) const = default;

  int score() const;
  int delivered() const;
  double run_time_s() const;
  const Part* part(int id) const;
};

// ---- Apply ----------------------------------------------------------------

struct Context {
  const Field& field;
  const Rules& rules;
};

// ---- Events: what a change caused ---------------------------------------

enum class EventType {
  PartSeen,           // a drawn part seen for the first time in the run
  Placement,          // placed at the right machine: processing starts (a point)
  WrongPlacement,     // at a machine that does not take its type, or not final when delivered
  Processed,          // the machine's delay ended: the part has its new type
  ProcessingAborted,  // taken off the machine before the delay ended
  Delivered,          // a final part in the outgoing warehouse (a point)
  TrialStarted,
  TrialStopped,
  RunStarted,
  RunStopped,
  RoundSet,
  ManualScore,
  RunReset,
  RunTimeFollowed,  // the run's start moved to agree with the clock's run time
};
const char* to_string(EventType type);  // the wire's names: "part_seen", "placement", ...
// A run's result is final or corrected by this event (the journal records the run).
bool settles_run(EventType type);

// What each event says beyond its part, zone and points: one struct per
// event type, in EventType's order (engine.cpp's static_asserts hold the two
// together), so an event's content is checked by the compiler and a new
// event type cannot be emitted without saying what it carries. They become
// JSON only at the edge (to_proto: the wire's `detail`).
namespace event {
struct PartSeen {
  bool operator==(const PartSeen&) const = default;
};
struct Placement {
  std::string type_before, machine;
  double ready_at_s = 0;  // run time at which the machine's delay ends
  bool operator==(const Placement&) const = default;
};
struct WrongPlacement {
  std::string type, zone_kind;
  bool operator==(const WrongPlacement&) const = default;
};
struct Processed {
  std::string machine, type_before, type_after;
  bool operator==(const Processed&) const = default;
};
struct ProcessingAborted {
  std::string machine;
  bool operator==(const ProcessingAborted&) const = default;
};
struct Delivered {
  int slot = 0;
  double arrival_s = 0;
  bool operator==(const Delivered&) const = default;
};
struct TrialStarted {
  std::int64_t trial_id = 0;
  int round = 0;
  std::string team;
  bool operator==(const TrialStarted&) const = default;
};
struct TrialStopped {
  std::int64_t trial_id = 0;
  bool operator==(const TrialStopped&) const = default;
};
struct RunStarted {
  std::int64_t trial_id = 0;
  int round = 0, run = 0;
  std::string team;
  std::vector<proto::DrawnPart> draw;
  bool rehearsal = false;
  std::optional<std::uint64_t> draw_seed;
  // The timings in force (a flag may override rules.json's), so that a
  // recording of the events re-scores with them.
  double machine_processing_delay_s = 0, placement_dwell_s = 0;
  // From the trial's second run on: the spacing since the last start, and
  // whether it held (the clock enforces it; the referee records it).
  std::optional<double> since_last_start_s;
  std::optional<bool> spacing_ok;
  bool operator==(const RunStarted&) const = default;
};
struct RunStopped {
  std::int64_t trial_id = 0;
  int round = 0, run = 0, score = 0, delivered = 0;
  double time_s = 0;
  std::string team;
  bool operator==(const RunStopped&) const = default;
};
struct RoundSet {
  int round = 0;
  bool operator==(const RoundSet&) const = default;
};
struct ManualScore {
  std::string by;
  int score_after = 0;
  bool operator==(const ManualScore&) const = default;
};
struct RunReset {
  std::string by;
  bool operator==(const RunReset&) const = default;
};
struct RunTimeFollowed {
  double shift_s = 0, clock_run_time_s = 0;
  bool operator==(const RunTimeFollowed&) const = default;
};
}  // namespace event

using EventDetail =
    std::variant<event::PartSeen, event::Placement, event::WrongPlacement, event::Processed,
                 event::ProcessingAborted, event::Delivered, event::TrialStarted,
                 event::TrialStopped, event::RunStarted, event::RunStopped, event::RoundSet,
                 event::ManualScore, event::RunReset, event::RunTimeFollowed>;

struct Event {
  EventDetail detail;  // what happened, and what it says
  double run_time_s = 0;
  std::optional<int> part_id;
  std::optional<std::string> zone;
  int points = 0;
  std::optional<std::string> reason;
  std::optional<proto::FrameRef> frame;  // the camera frame that caused it (the audit trail)
  EventType type() const { return static_cast<EventType>(detail.index()); }
  bool operator==(const Event&) const = default;
};

// The wire form of an event's detail (its frame included).
Json detail_json(const Event& event);

// The wire form (seq and stamp_ns left for the publisher).
proto::RefereeEvent to_proto(const Event& event);

struct Applied {
  State state;
  std::vector<Event> events;
  bool changed = false;                 // state differs from the input
  std::optional<std::string> rejected;  // why a command was refused (state unchanged)
};

Applied apply(const State& state, const Change& change, const Context& context);

// The wire form of the state (seq and stamp_ns left for the publisher);
// the parts' colours are the rules' (types.color), white once delivered.
proto::RefereeState to_proto(const State& state, const Rules& rules);
proto::RefereeState to_proto(const State& state);  // with the shipped rules

// JSON forms for the journal (type-tagged changes; whole state).
Json change_to_json(const Change& change);
Result<Change> change_from_json(const Json& j);
Json state_to_json(const State& state);
Result<State> state_from_json(const Json& j);

}  // namespace raf::referee
