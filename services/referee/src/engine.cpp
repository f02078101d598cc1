#include "raf/referee/engine.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <type_traits>

#include "raf/teams.hpp"

namespace raf::referee {

namespace {

constexpr double kNsPerS = 1e9;
constexpr const char* kOutStage = "out";
// The referee's run time may differ from the clock's by this much before it
// follows the clock (the mapping of the clock's stamps jitters by far less).
constexpr std::int64_t kRunTimeToleranceNs = 100'000'000;

// Builds events and keeps the bookkeeping of one apply() call together.
struct Step {
  State s;
  const Context& ctx;
  std::vector<Event> events;

  double run_time_s() const { return s.run_time_s(); }

  Event& emit(EventDetail detail, const Part* part = nullptr, int points = 0) {
    Event e;
    e.detail = std::move(detail);
    e.run_time_s = run_time_s();
    e.points = points;
    if (part) {
      e.part_id = part->id;
      if (!part->zone.empty()) e.zone = part->zone;
    }
    events.push_back(std::move(e));
    return events.back();
  }

  void advance_time(std::int64_t t_ns) { s.now_ns = std::max(s.now_ns, t_ns); }

  static std::int64_t seconds_to_ns(double seconds) {
    return static_cast<std::int64_t>(std::llround(std::max(0.0, seconds) * kNsPerS));
  }

  // A clock's tick says its run time at t: the run's start follows it when
  // the two disagree by more than the jitter of their mapping (after a
  // restart of either across a reboot, say), so that arrival times and the
  // run's time have the clock's run as their one source.
  void follow_clock_run_time(std::int64_t t_ns, double clock_run_time_s) {
    const std::int64_t started = t_ns - seconds_to_ns(clock_run_time_s);
    const std::int64_t shift = started - s.run_started_ns;
    if (std::llabs(shift) <= kRunTimeToleranceNs) return;
    s.run_started_ns = started;
    emit(event::RunTimeFollowed{static_cast<double>(shift) / kNsPerS, clock_run_time_s});
  }

  // Awards the stage's point once per part (so a part can never give more
  // than its type's maximum, whatever is repeated).
  int award(Part& part, const std::string& stage) {
    // And never more than the rules' max_points of the type it started as.
    const auto* initial = ctx.rules.type(part.initial_type);
    if (initial && part.points >= initial->max_points) return 0;
    if (std::find(part.scored_stages.begin(), part.scored_stages.end(), stage) !=
        part.scored_stages.end()) {
      return 0;
    }
    part.scored_stages.push_back(stage);
    part.points += 1;
    return 1;
  }

  void finish_processing() {
    for (auto& part : s.parts) {
      if (part.status != PartStatus::OnProcess || part.ready_at_ns > s.now_ns) continue;
      const auto* type = ctx.rules.type(part.type);
      const std::string before = part.type;
      if (type && type->becomes) part.type = *type->becomes;
      part.status = PartStatus::OnField;
      emit(event::Processed{part.machine, before, part.type}, &part);
      part.machine.clear();
    }
  }

  void wrong_placement(const Part& part, const Zone& zone, const std::string& why) {
    emit(event::WrongPlacement{part.type, to_string(zone.kind)}, &part).reason = why;
  }

  void place(Part& part, const Zone& zone) {
    const auto* type = ctx.rules.type(part.type);
    if (!type || part.status == PartStatus::Done) return;
    if (zone.kind == ZoneKind::Outgoing) {
      if (type->machine) {
        wrong_placement(part, zone, "a non-final part in the outgoing warehouse");
        return;
      }
      part.status = PartStatus::Done;
      part.arrival_s = run_time_s();
      const int points = award(part, kOutStage);
      emit(event::Delivered{zone.slot, *part.arrival_s}, &part, points);
      return;
    }
    if (zone.kind != ZoneKind::MachineInput) return;  // warehouses in, machine outputs: neutral
    if (part.status == PartStatus::OnProcess) return;
    if (!type->machine || *type->machine != zone.machine_type) {
      wrong_placement(part, zone,
                      "a " + part.type + " part at a machine of type " + zone.machine_type);
      return;
    }
    part.status = PartStatus::OnProcess;
    part.machine = zone.machine;
    part.ready_at_ns =
        s.now_ns + static_cast<std::int64_t>(ctx.rules.machine_processing_delay_s * kNsPerS);
    const int points = award(part, zone.machine_type);
    emit(event::Placement{part.type, zone.machine, (part.ready_at_ns - s.run_started_ns) / kNsPerS},
         &part, points);
  }

  // One observation of a part: position, zone, dwell, and placement.
  void observe(Part& part, const SeenPart& seen, std::int64_t t_ns) {
    if (part.status == PartStatus::Unassigned) {
      part.status = PartStatus::OnField;
      emit(event::PartSeen{}, &part);
    }
    part.x_mm = seen.x_mm;
    part.y_mm = seen.y_mm;
    const Vec2 p(seen.x_mm, seen.y_mm);
    const Zone* zone = ctx.field.zone_at(p);
    const std::string zone_name = zone ? zone->name : "";
    const double moved = std::hypot(seen.x_mm - part.rest_x_mm, seen.y_mm - part.rest_y_mm);
    if (!part.resting || zone_name != part.zone || moved > ctx.rules.placement_still_mm) {
      part.resting = true;
      part.rest_x_mm = seen.x_mm;
      part.rest_y_mm = seen.y_mm;
      part.rest_since_ns = t_ns;
    }
    part.zone = zone_name;
    if (part.zone != part.placed_zone) part.placed_zone.clear();  // it left its place
    if (part.status == PartStatus::OnProcess && part.placed_zone.empty()) {
      // Taken off the machine before the delay ended: not processed.
      part.status = PartStatus::OnField;
      emit(event::ProcessingAborted{part.machine}, &part);
      part.machine.clear();
    }
    const double rested_s = static_cast<double>(t_ns - part.rest_since_ns) / kNsPerS;
    if (zone && part.placed_zone.empty() && rested_s >= ctx.rules.placement_dwell_s) {
      part.placed_zone = zone_name;
      place(part, *zone);
    }
  }

  void detections(const DetectionsFrame& frame) {
    if (!s.run_active) return;  // between runs nothing is scored
    advance_time(frame.t_ns);
    s.last_frame = proto::FrameRef{frame.camera_id, frame.frame};
    if (frame.reprojection_error_px) s.reprojection_error_px = frame.reprojection_error_px;
    finish_processing();
    const std::size_t first_event = events.size();
    for (const auto& seen : frame.parts) {
      auto it = std::find_if(s.parts.begin(), s.parts.end(),
                             [&](const Part& p) { return p.id == seen.id; });
      if (it != s.parts.end()) observe(*it, seen, s.now_ns);
    }
    // Which frame did it: the camera's own numbering, for the audit trail.
    for (std::size_t i = first_event; i < events.size(); ++i) {
      events[i].frame = proto::FrameRef{frame.camera_id, frame.frame};
    }
    finish_processing();
  }

  void record_best(const RunRecord& run) {
    auto it = std::find_if(s.best_runs.begin(), s.best_runs.end(),
                           [&](const RunRecord& r) { return r.round == run.round; });
    if (it == s.best_runs.end()) {
      s.best_runs.push_back(run);
    } else if (better_run(run, *it, ctx.rules.tie_break) ||
               (it->trial_id == run.trial_id && it->run == run.run)) {
      *it = run;
    }
    std::sort(s.best_runs.begin(), s.best_runs.end(),
              [](const RunRecord& a, const RunRecord& b) { return a.round < b.round; });
  }

  void stop_run(std::int64_t t_ns, std::optional<double> clock_run_time_s = std::nullopt) {
    if (!s.run_active) return;
    advance_time(t_ns);
    finish_processing();
    s.run_active = false;
    // The clock's run time, when it gave it, is the run's time.
    s.run_stopped_ns =
        clock_run_time_s ? s.run_started_ns + seconds_to_ns(*clock_run_time_s) : s.now_ns;
    RunRecord rec{s.trial_id,    s.team,       s.round,          s.run,           s.score(),
                  s.delivered(), run_time_s(), s.run_started_ns, s.run_stopped_ns};
    s.last_run = rec;
    record_best(rec);
    emit(event::RunStopped{rec.trial_id, rec.round, rec.run, rec.score, rec.delivered, rec.time_s,
                           rec.team},
         nullptr, rec.score);
  }

  void start_trial(std::int64_t trial_id, int round, std::int64_t t_ns, const std::string& team) {
    stop_run(t_ns);
    advance_time(t_ns);
    s.trial_id = trial_id > 0 ? trial_id : s.trial_id + 1;
    s.team = team;
    s.trial_active = true;
    s.trial_started_ns = s.now_ns;
    s.round = std::clamp(round, 1, 3);
    s.run = 0;
    s.last_run_start_ns = 0;
    emit(event::TrialStarted{s.trial_id, s.round, s.team});
  }

  void start_run(const RunStarted& c) {
    const std::int64_t trial_id = c.trial_id > 0 ? c.trial_id : s.trial_id;
    if (!s.trial_active || trial_id != s.trial_id) start_trial(trial_id, c.round, c.t_ns, c.team);
    stop_run(c.t_ns);
    advance_time(c.t_ns);
    s.round = std::clamp(c.round, 1, 3);
    s.run = c.run > 0 ? c.run : s.run + 1;
    s.run_active = true;
    // The run began at c.t_ns (earlier than now for a late announcement).
    const std::int64_t began = std::min(c.t_ns, s.now_ns);
    const double since_last_s =
        s.last_run_start_ns > 0 ? (began - s.last_run_start_ns) / kNsPerS : -1;
    s.run_started_ns = began;
    s.run_stopped_ns = 0;
    s.last_run_start_ns = began;
    s.manual_adjustment = 0;
    s.parts.clear();
    for (const auto& drawn : c.draw) {
      Part part;
      part.id = drawn.id;
      part.slot = drawn.slot;
      part.initial_type = part.type = drawn.type;
      s.parts.push_back(part);
    }
    event::RunStarted e{s.trial_id,
                        s.round,
                        s.run,
                        s.team,
                        c.draw,
                        c.rehearsal,
                        c.draw_seed,
                        ctx.rules.machine_processing_delay_s,
                        ctx.rules.placement_dwell_s,
                        std::nullopt,
                        std::nullopt};
    if (since_last_s >= 0) {
      e.since_last_start_s = since_last_s;
      e.spacing_ok = since_last_s + 1e-9 >= ctx.rules.spacing_s(s.round);
    }
    emit(std::move(e));
  }
};

std::optional<std::string> validate_draw(const RunStarted& c, const Rules& rules) {
  if (c.draw.empty()) return "a run needs the draw (the parts and their types)";
  std::vector<int> ids;
  for (const auto& d : c.draw) {
    if (!rules.type(d.type))
      return "unknown part type '" + d.type + "' for part " + std::to_string(d.id);
    if (std::find(ids.begin(), ids.end(), d.id) != ids.end()) {
      return "part " + std::to_string(d.id) + " drawn twice";
    }
    ids.push_back(d.id);
  }
  if (c.round < 1 || c.round > 3) return "round must be 1, 2 or 3";
  return std::nullopt;
}

}  // namespace

const char* to_string(PartStatus status) {
  switch (status) {
    case PartStatus::Unassigned:
      return "Unassigned";
    case PartStatus::OnField:
      return "OnField";
    case PartStatus::OnProcess:
      return "OnProcess";
    case PartStatus::Done:
      return "Done";
  }
  return "Unassigned";
}

bool better_run(const RunRecord& a, const RunRecord& b, const std::vector<TieBreak>& tie_break) {
  if (a.score != b.score) return a.score > b.score;
  for (const TieBreak rule : tie_break) {
    switch (rule) {
      case TieBreak::DeliveredPartsDesc:
        if (a.delivered != b.delivered) return a.delivered > b.delivered;
        break;
      case TieBreak::TimeAsc:
        if (a.time_s != b.time_s) return a.time_s < b.time_s;
        break;
    }
  }
  return false;
}

int State::score() const {
  int total = manual_adjustment;
  for (const auto& p : parts) total += p.points;
  return total;
}

int State::delivered() const {
  return static_cast<int>(std::count_if(
      parts.begin(), parts.end(), [](const Part& p) { return p.status == PartStatus::Done; }));
}

double State::run_time_s() const {
  if (run_started_ns == 0) return 0;
  const auto end = run_active ? now_ns : run_stopped_ns;
  return std::max<std::int64_t>(0, end - run_started_ns) / kNsPerS;
}

const Part* State::part(int id) const {
  for (const auto& p : parts) {
    if (p.id == id) return &p;
  }
  return nullptr;
}

std::int64_t change_time_ns(const Change& change) {
  return std::visit([](const auto& c) { return c.t_ns; }, change.body);
}

namespace {

// One handler per change. std::visit needs an operator() for every type of
// ChangeBody, so a new change that nobody handles does not compile. Each
// returns why the change is refused, or nothing when it was applied to step.
struct Handlers {
  Step& step;
  const State& before;
  using Verdict = std::optional<std::string>;

  Verdict operator()(const DetectionsFrame& c) const {
    step.detections(c);
    return std::nullopt;
  }

  Verdict operator()(const TrialStarted& c) const {
    if (before.trial_active && c.trial_id == before.trial_id && c.trial_id > 0)
      return "trial " + std::to_string(c.trial_id) + " is already running";
    if (!c.team.empty()) {
      if (auto why = team_id_error(c.team); !why.empty()) return why;
    }
    step.start_trial(c.trial_id, c.round, c.t_ns, c.team);
    return std::nullopt;
  }

  Verdict operator()(const TrialStopped& c) const {
    if (!before.trial_active) return "no trial is running";
    step.stop_run(c.t_ns);
    step.s.trial_active = false;
    step.emit(event::TrialStopped{before.trial_id});
    return std::nullopt;
  }

  Verdict operator()(const RunStarted& c) const {
    if (auto why = validate_draw(c, step.ctx.rules)) return why;
    const bool repeat = before.run_active && c.run > 0 && c.run == before.run &&
                        (c.trial_id == 0 || c.trial_id == before.trial_id);
    if (repeat) return "run " + std::to_string(c.run) + " is already running";
    step.start_run(c);
    return std::nullopt;
  }

  Verdict operator()(const RunStopped& c) const {
    if (!before.run_active) return "no run is running";
    step.stop_run(c.t_ns, c.run_time_s);
    return std::nullopt;
  }

  Verdict operator()(const RoundSet& c) const {
    if (c.round < 1 || c.round > 3) return "round must be 1, 2 or 3";
    if (before.run_active) return "stop the run before changing the round";
    if (c.round == before.round) return "already round " + std::to_string(c.round);
    step.advance_time(c.t_ns);
    step.s.round = c.round;
    step.emit(event::RoundSet{c.round});
    return std::nullopt;
  }

  Verdict operator()(const ManualScore& c) const {
    if (c.delta != 1 && c.delta != -1) return "delta must be +1 or -1";
    if (c.reason.empty()) return "a manual score change needs a reason";
    if (before.run == 0) return "no run to change the score of";
    step.advance_time(c.t_ns);
    State& s = step.s;
    s.manual_adjustment += c.delta;
    if (!s.run_active && s.last_run && s.last_run->run == s.run) {
      s.last_run->score = s.score();
      step.record_best(*s.last_run);
    }
    step.emit(event::ManualScore{c.by, s.score()}, nullptr, c.delta).reason = c.reason;
    return std::nullopt;
  }

  Verdict operator()(const ResetRun& c) const {
    if (!before.run_active) return "no run is running";
    step.advance_time(c.t_ns);
    for (auto& part : step.s.parts) {
      Part fresh;
      fresh.id = part.id;
      fresh.slot = part.slot;
      fresh.initial_type = fresh.type = part.initial_type;
      part = fresh;
    }
    step.s.manual_adjustment = 0;
    step.emit(event::RunReset{c.by});
    return std::nullopt;
  }

  Verdict operator()(const Tick& c) const {
    // Only a running match moves with time; otherwise a tick is no change.
    if (!before.run_active) return std::nullopt;
    step.advance_time(c.t_ns);
    if (c.run_time_s) step.follow_clock_run_time(c.t_ns, *c.run_time_s);
    step.finish_processing();
    return std::nullopt;
  }
};

}  // namespace

Applied apply(const State& state, const Change& change, const Context& context) {
  Step step{state, context, {}};
  Applied out;
  if (auto why = std::visit(Handlers{step, state}, change.body)) {
    out.state = state;
    out.rejected = std::move(why);
    return out;
  }
  out.state = std::move(step.s);
  out.events = std::move(step.events);
  out.changed = !(out.state == state);
  return out;
}

const char* to_string(EventType type) {
  switch (type) {
    case EventType::PartSeen:
      return "part_seen";
    case EventType::Placement:
      return "placement";
    case EventType::WrongPlacement:
      return "wrong_placement";
    case EventType::Processed:
      return "processed";
    case EventType::ProcessingAborted:
      return "processing_aborted";
    case EventType::Delivered:
      return "delivered";
    case EventType::TrialStarted:
      return "trial_started";
    case EventType::TrialStopped:
      return "trial_stopped";
    case EventType::RunStarted:
      return "run_started";
    case EventType::RunStopped:
      return "run_stopped";
    case EventType::RoundSet:
      return "round_set";
    case EventType::ManualScore:
      return "manual_score";
    case EventType::RunReset:
      return "run_reset";
    case EventType::RunTimeFollowed:
      return "run_time_followed";
  }
  return "?";
}

bool settles_run(EventType type) {
  return type == EventType::RunStopped || type == EventType::ManualScore;
}

// EventDetail's alternatives are in EventType's order: type() is the index.
template <EventType T, class Detail>
constexpr bool at_its_type() {
  return std::is_same_v<std::variant_alternative_t<static_cast<std::size_t>(T), EventDetail>,
                        Detail>;
}
static_assert(std::variant_size_v<EventDetail> ==
              static_cast<std::size_t>(EventType::RunTimeFollowed) + 1);
static_assert(at_its_type<EventType::PartSeen, event::PartSeen>());
static_assert(at_its_type<EventType::Placement, event::Placement>());
static_assert(at_its_type<EventType::WrongPlacement, event::WrongPlacement>());
static_assert(at_its_type<EventType::Processed, event::Processed>());
static_assert(at_its_type<EventType::ProcessingAborted, event::ProcessingAborted>());
static_assert(at_its_type<EventType::Delivered, event::Delivered>());
static_assert(at_its_type<EventType::TrialStarted, event::TrialStarted>());
static_assert(at_its_type<EventType::TrialStopped, event::TrialStopped>());
static_assert(at_its_type<EventType::RunStarted, event::RunStarted>());
static_assert(at_its_type<EventType::RunStopped, event::RunStopped>());
static_assert(at_its_type<EventType::RoundSet, event::RoundSet>());
static_assert(at_its_type<EventType::ManualScore, event::ManualScore>());
static_assert(at_its_type<EventType::RunReset, event::RunReset>());
static_assert(at_its_type<EventType::RunTimeFollowed, event::RunTimeFollowed>());

namespace {

// Each event's detail as the wire carries it (raf.referee.event's `detail`).
struct DetailJson {
  Json operator()(const event::PartSeen&) const { return Json::object(); }
  Json operator()(const event::Placement& d) const {
    return {{"type_before", d.type_before}, {"machine", d.machine}, {"ready_at_s", d.ready_at_s}};
  }
  Json operator()(const event::WrongPlacement& d) const {
    return {{"type", d.type}, {"zone_kind", d.zone_kind}};
  }
  Json operator()(const event::Processed& d) const {
    return {{"machine", d.machine}, {"type_before", d.type_before}, {"type_after", d.type_after}};
  }
  Json operator()(const event::ProcessingAborted& d) const { return {{"machine", d.machine}}; }
  Json operator()(const event::Delivered& d) const {
    return {{"slot", d.slot}, {"arrival_s", d.arrival_s}};
  }
  Json operator()(const event::TrialStarted& d) const {
    return {{"trial_id", d.trial_id}, {"round", d.round}, {"team", d.team}};
  }
  Json operator()(const event::TrialStopped& d) const { return {{"trial_id", d.trial_id}}; }
  Json operator()(const event::RunStarted& d) const {
    Json j = {{"trial_id", d.trial_id},
              {"round", d.round},
              {"run", d.run},
              {"team", d.team},
              {"draw", d.draw},
              {"rehearsal", d.rehearsal},
              {"machine_processing_delay_s", d.machine_processing_delay_s},
              {"placement_dwell_s", d.placement_dwell_s}};
    // A 64-bit seed as a string: JSON readers that hold numbers as doubles
    // would round it.
    if (d.draw_seed) j["draw_seed"] = std::to_string(*d.draw_seed);
    if (d.since_last_start_s) j["since_last_start_s"] = *d.since_last_start_s;
    if (d.spacing_ok) j["spacing_ok"] = *d.spacing_ok;
    return j;
  }
  Json operator()(const event::RunStopped& d) const {
    return {{"trial_id", d.trial_id},   {"round", d.round},   {"run", d.run},  {"score", d.score},
            {"delivered", d.delivered}, {"time_s", d.time_s}, {"team", d.team}};
  }
  Json operator()(const event::RoundSet& d) const { return {{"round", d.round}}; }
  Json operator()(const event::ManualScore& d) const {
    return {{"by", d.by}, {"score_after", d.score_after}};
  }
  Json operator()(const event::RunReset& d) const { return {{"by", d.by}}; }
  Json operator()(const event::RunTimeFollowed& d) const {
    return {{"shift_s", d.shift_s}, {"clock_run_time_s", d.clock_run_time_s}};
  }
};

}  // namespace

Json detail_json(const Event& e) {
  Json j = std::visit(DetailJson{}, e.detail);
  if (e.frame) {
    j["camera_id"] = e.frame->camera_id;
    j["frame"] = e.frame->frame;
  }
  return j;
}

proto::RefereeEvent to_proto(const Event& e) {
  proto::RefereeEvent out;
  out.type = to_string(e.type());
  out.run_time_s = e.run_time_s;
  out.part_id = e.part_id;
  out.zone = e.zone;
  out.points = e.points;
  out.reason = e.reason;
  out.detail = detail_json(e);
  return out;
}

proto::RefereeState to_proto(const State& s) {
  static const Rules shipped;
  return to_proto(s, shipped);
}

proto::RefereeState to_proto(const State& s, const Rules& rules) {
  proto::RefereeState out;
  out.round = s.round;
  out.trial_id = s.trial_id;
  out.trial_active = s.trial_active;
  out.team = s.team;
  out.run = s.run;
  out.run_active = s.run_active;
  out.run_time_s = s.run_time_s();
  out.score = s.score();
  out.manual_adjustment = s.manual_adjustment;
  out.delivered = s.delivered();
  for (const auto& p : s.parts) {
    proto::PartState ps;
    ps.id = p.id;
    ps.initial_type = p.initial_type;
    ps.type = p.type;
    ps.state = to_string(p.status);
    const auto* type = rules.type(p.type);
    ps.color = p.status == PartStatus::Done ? "White" : type ? type->color : "Blue";
    ps.x_mm = p.x_mm;
    ps.y_mm = p.y_mm;
    if (!p.zone.empty()) ps.zone = p.zone;
    ps.arrival_s = p.arrival_s;
    ps.points = p.points;
    out.parts.push_back(ps);
  }
  for (const auto& r : s.best_runs) {
    out.best_runs.push_back({r.round, r.run, r.score, r.delivered, r.time_s});
  }
  out.camera_reprojection_error_px = s.reprojection_error_px;
  out.last_frame = s.last_frame;
  out.journal_seq = s.journal_seq;
  return out;
}

}  // namespace raf::referee
