#include "raf/referee/engine.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>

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

  Event& emit(EventType type, const Part* part = nullptr, int points = 0) {
    Event e;
    e.type = type;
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
    emit(EventType::RunTimeFollowed).detail = {{"shift_s", static_cast<double>(shift) / kNsPerS},
                                               {"clock_run_time_s", clock_run_time_s}};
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
      auto& e = emit(EventType::Processed, &part);
      e.detail = {{"machine", part.machine}, {"type_before", before}, {"type_after", part.type}};
      part.machine.clear();
    }
  }

  void wrong_placement(const Part& part, const Zone& zone, const std::string& why) {
    auto& e = emit(EventType::WrongPlacement, &part);
    e.reason = why;
    e.detail = {{"type", part.type}, {"zone_kind", to_string(zone.kind)}};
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
      auto& e = emit(EventType::Delivered, &part, points);
      e.detail = {{"slot", zone.slot}, {"arrival_s", *part.arrival_s}};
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
    auto& e = emit(EventType::Placement, &part, points);
    e.detail = {{"type_before", part.type},
                {"machine", zone.machine},
                {"ready_at_s", (part.ready_at_ns - s.run_started_ns) / kNsPerS}};
  }

  // One observation of a part: position, zone, dwell, and placement.
  void observe(Part& part, const SeenPart& seen, std::int64_t t_ns) {
    if (part.status == PartStatus::Unassigned) {
      part.status = PartStatus::OnField;
      emit(EventType::PartSeen, &part);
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
      auto& e = emit(EventType::ProcessingAborted, &part);
      e.detail = {{"machine", part.machine}};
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
      if (!events[i].detail.is_object()) events[i].detail = Json::object();
      events[i].detail["camera_id"] = frame.camera_id;
      events[i].detail["frame"] = frame.frame;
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
    auto& e = emit(EventType::RunStopped, nullptr, rec.score);
    e.detail = {{"trial_id", rec.trial_id}, {"round", rec.round},         {"run", rec.run},
                {"score", rec.score},       {"delivered", rec.delivered}, {"time_s", rec.time_s},
                {"team", rec.team}};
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
    auto& e = emit(EventType::TrialStarted);
    e.detail = {{"trial_id", s.trial_id}, {"round", s.round}, {"team", s.team}};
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
    auto& e = emit(EventType::RunStarted);
    Json draw = Json::array();
    for (const auto& d : c.draw) draw.push_back({{"slot", d.slot}, {"id", d.id}, {"type", d.type}});
    const double spacing = ctx.rules.spacing_s(s.round);
    e.detail = {{"trial_id", s.trial_id}, {"round", s.round}, {"run", s.run},
                {"team", s.team},         {"draw", draw},     {"rehearsal", c.rehearsal}};
    if (c.draw_seed) e.detail["draw_seed"] = std::to_string(*c.draw_seed);
    // The timings in force (a flag may override rules.json's), so that a
    // recording of the events re-scores with them.
    e.detail["machine_processing_delay_s"] = ctx.rules.machine_processing_delay_s;
    e.detail["placement_dwell_s"] = ctx.rules.placement_dwell_s;
    if (since_last_s >= 0) {
      // The clock enforces the spacing; the referee records whether it held.
      e.detail["since_last_start_s"] = since_last_s;
      e.detail["spacing_ok"] = since_last_s + 1e-9 >= spacing;
    }
  }
};

bool same_draw(const std::vector<proto::DrawnPart>& a, const std::vector<proto::DrawnPart>& b) {
  return std::equal(a.begin(), a.end(), b.begin(), b.end(), [](const auto& x, const auto& y) {
    return x.slot == y.slot && x.id == y.id && x.type == y.type;
  });
}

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

bool RunStarted::operator==(const RunStarted& o) const {
  return t_ns == o.t_ns && trial_id == o.trial_id && round == o.round && run == o.run &&
         same_draw(draw, o.draw) && team == o.team && draw_seed == o.draw_seed &&
         rehearsal == o.rehearsal;
}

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
    step.emit(EventType::TrialStopped).detail = {{"trial_id", before.trial_id}};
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
    step.emit(EventType::RoundSet).detail = {{"round", c.round}};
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
    auto& e = step.emit(EventType::ManualScore, nullptr, c.delta);
    e.reason = c.reason;
    e.detail = {{"by", c.by}, {"score_after", s.score()}};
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
    step.emit(EventType::RunReset).detail = {{"by", c.by}};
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

proto::RefereeEvent to_proto(const Event& e) {
  proto::RefereeEvent out;
  out.type = to_string(e.type);
  out.run_time_s = e.run_time_s;
  out.part_id = e.part_id;
  out.zone = e.zone;
  out.points = e.points;
  out.reason = e.reason;
  out.detail = e.detail;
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
