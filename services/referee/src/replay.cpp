#include "raf/referee/replay.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <sstream>
#include <tuple>

#include "raf/parse.hpp"
#include "raf/referee/camera_clocks.hpp"

namespace raf::referee {

Result<std::vector<proto::DrawnPart>> parse_parts_spec(const std::string& spec) {
  std::vector<proto::DrawnPart> draw;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto colon = item.find(':');
    if (colon == std::string::npos) return make_error("--parts: '" + item + "': want ID:TYPE");
    proto::DrawnPart part;
    part.slot = static_cast<int>(draw.size()) + 1;
    const auto id =
        parse_int(std::string_view(item).substr(0, colon), 0, std::numeric_limits<int>::max());
    if (!id) return make_error("--parts: '" + item + "': the id is not a number");
    part.id = *id;
    part.type = item.substr(colon + 1);
    if (part.type != "R" && part.type != "G" && part.type != "B") {
      return make_error("--parts: '" + item + "': TYPE must be R, G or B");
    }
    draw.push_back(part);
  }
  if (draw.empty()) return make_error("--parts: no parts given");
  return draw;
}

DetectionsFrame to_frame(const proto::Detections& d, std::int64_t t_ns) {
  DetectionsFrame frame;
  frame.t_ns = t_ns;
  for (const auto& p : d.parts) {
    if (p.smoothing == "invalid") continue;
    frame.parts.push_back({p.id, p.x_mm, p.y_mm});
  }
  if (d.camera_pose) frame.reprojection_error_px = d.camera_pose->reprojection_error_px;
  frame.camera_id = d.camera_id;
  frame.frame = d.frame;
  return frame;
}

Result<RecordedFrame> parse_detections_line(const std::string& line) {
  auto doc = Json::parse(line, nullptr, false);
  if (!doc.is_object()) return make_error("not a JSON object");
  RecordedFrame out;
  // A raf-tap line: the message, and when the recorder received it.
  if (doc.contains("msg") && doc.contains("recv_ns")) {
    if (!doc["recv_ns"].is_number_integer()) return make_error("recv_ns: not an integer");
    out.recv_ns = doc["recv_ns"].get<std::int64_t>();
    Json msg = doc["msg"];
    doc = std::move(msg);
    if (!doc.is_object()) return make_error("msg: not a JSON object");
  }
  // Recordings may leave out the envelope; the payload is what is checked.
  if (!doc.contains("schema")) doc["schema"] = proto::Detections::kSchema.str();
  if (!doc.contains("seq")) doc["seq"] = 1;
  if (!doc.contains("stamp_ns")) {
    const bool stamped = doc.contains("t_capture_ns") && doc["t_capture_ns"].is_number_integer();
    doc["stamp_ns"] = stamped ? doc["t_capture_ns"] : Json(0);
  }
  auto decoded = proto::decode<proto::Detections>(doc.dump());
  if (!decoded) return make_error(decoded.error().message);
  out.detections = std::move(*decoded);
  return out;
}

namespace {

// Where a replay's own clock starts (any positive time: 0 means "never" in
// the state).
constexpr std::int64_t kReplayClockStartNs = 1'000'000'000;
constexpr std::int64_t kDefaultFramePeriodNs = 100'000'000;

std::int64_t capture_stamp(const proto::Detections& d) {
  return d.t_capture_ns > 0 ? d.t_capture_ns : d.stamp_ns;
}

// The recording's frame period: the median of stamp steps per frame-counter
// step of consecutive frames of one camera (a few wrong stamps cannot move a
// median).
std::int64_t frame_period_ns(const std::vector<RecordedFrame>& frames) {
  std::map<std::string, const proto::Detections*> last;
  std::vector<std::int64_t> steps;
  for (const auto& f : frames) {
    const auto& d = f.detections;
    auto it = last.find(d.camera_id);
    if (it != last.end()) {
      const std::int64_t ds = capture_stamp(d) - capture_stamp(*it->second);
      const std::int64_t df = std::max<std::int64_t>(1, d.frame - it->second->frame);
      if (ds > 0 && d.frame >= it->second->frame) steps.push_back(ds / df);
    }
    last[d.camera_id] = &d;
  }
  if (steps.empty()) return kDefaultFramePeriodNs;
  std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(steps.size() / 2),
                   steps.end());
  return std::max<std::int64_t>(1, steps[steps.size() / 2]);
}

// A stand-in for the receive time of recorded frames that lack one: each
// camera's frame counter at the recording's period (the counter does not
// step with the camera's clock), never going back; a counter that restarts
// (the camera restarted) goes on one period later, a repeated number adds
// nothing. Recordings whose counters do not advance fall back to one period
// per line.
class ArrivalClock {
 public:
  ArrivalClock(std::int64_t period_ns, bool counters_advance)
      : period_ns_(period_ns), counters_(counters_advance) {}
  std::int64_t arrival(const proto::Detections& d) {
    if (!counters_) return last_ns_ = last_ns_ == 0 ? kReplayClockStartNs : last_ns_ + period_ns_;
    auto [it, fresh] = cameras_.try_emplace(d.camera_id);
    Counter& c = it->second;
    if (fresh || d.frame < c.last_frame) {
      c.base_ns = last_ns_ == 0 ? kReplayClockStartNs : last_ns_ + period_ns_;
      c.first_frame = d.frame;
    }
    c.last_frame = d.frame;
    last_ns_ = std::max(last_ns_, c.base_ns + (d.frame - c.first_frame) * period_ns_);
    return last_ns_;
  }

 private:
  struct Counter {
    std::int64_t base_ns = 0, first_frame = 0, last_frame = 0;
  };
  std::int64_t period_ns_;
  bool counters_;
  std::int64_t last_ns_ = 0;
  std::map<std::string, Counter> cameras_;
};

// Whether most consecutive frames of a camera have a larger frame number.
bool counters_advance(const std::vector<RecordedFrame>& frames) {
  std::map<std::string, std::int64_t> last;
  std::size_t pairs = 0, advancing = 0;
  for (const auto& f : frames) {
    const auto& d = f.detections;
    auto it = last.find(d.camera_id);
    if (it != last.end()) {
      ++pairs;
      if (d.frame > it->second) ++advancing;
    }
    last[d.camera_id] = d.frame;
  }
  return pairs > 0 && 2 * advancing >= pairs;
}

}  // namespace

ReplayResult replay(const std::vector<std::string>& lines, int round,
                    const std::vector<proto::DrawnPart>& draw, const Context& context) {
  ReplayResult out;
  std::vector<RecordedFrame> recorded;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].find_first_not_of(" \t\r\n") == std::string::npos) continue;
    auto d = parse_detections_line(lines[i]);
    if (!d) {
      ++out.bad_lines;
      if (out.errors.size() < 10) {
        out.errors.push_back("line " + std::to_string(i + 1) + ": " + d.error().message);
      }
      continue;
    }
    recorded.push_back(std::move(*d));
  }
  auto apply_change = [&](ChangeBody body) {
    auto applied = apply(out.state, Change{"replay", std::move(body)}, context);
    out.state = std::move(applied.state);
    for (const auto& e : applied.events) out.events.push_back(to_proto(e));
  };
  ArrivalClock arrivals(frame_period_ns(recorded), counters_advance(recorded));
  CameraClocks clocks;
  bool started = false;
  std::int64_t last_t = 0;
  for (const auto& r : recorded) {
    const std::int64_t recv = r.recv_ns ? *r.recv_ns : arrivals.arrival(r.detections);
    auto admitted = clocks.admit(r.detections, recv);
    ++out.frames;
    for (auto& frame : admitted.frames) {
      if (!started) {
        apply_change(TrialStarted{frame.t_ns, 1, round});
        apply_change(RunStarted{frame.t_ns, 1, round, 1, draw});
        started = true;
      }
      last_t = std::max(last_t, frame.t_ns);
      apply_change(std::move(frame));
    }
  }
  if (started) apply_change(RunStopped{last_t, std::nullopt});
  out.cameras = clocks.status(0);
  return out;
}

Json replay_report(const ReplayResult& result) {
  Json j = proto::to_json_doc(to_proto(result.state));
  j["seq"] = 1;
  Json events = Json::array();
  for (const auto& e : result.events) events.push_back(Json(e));
  j["events"] = events;
  j["frames"] = result.frames;
  j["bad_lines"] = result.bad_lines;
  j["cameras"] = Json(result.cameras);
  return j;
}

}  // namespace raf::referee

namespace raf::referee {

namespace {

// The clock's seed of the trial (a decimal string on the wire), for the journal.
std::optional<std::uint64_t> draw_seed(const proto::ClockRun& m) {
  std::uint64_t seed = 0;
  const auto& s = m.draw_seed;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), seed);
  if (s.empty() || ec != std::errc() || ptr != s.data() + s.size()) return std::nullopt;
  return seed;
}

}  // namespace

// Only the clock's run time is taken from a message, never its wall stamp:
// a run began run_time_s before the message (0 for a fresh start; more when
// the announcement is a late one), and a stop or a tick says how long the
// run has lasted by the clock.
std::optional<ChangeBody> clock_change(const proto::ClockRun& m, std::int64_t t_ns,
                                       const State& state) {
  const auto run_ns = static_cast<std::int64_t>(m.run_time_s * 1e9);
  if (m.event == "trial_started") return TrialStarted{t_ns, m.trial_id, m.round, m.team};
  if (m.event == "trial_stopped") return TrialStopped{t_ns};
  if (m.event == "run_started") {
    return RunStarted{t_ns - run_ns, m.trial_id, m.round,      m.run,
                      m.draw,        m.team,     draw_seed(m), m.rehearsal};
  }
  if (m.event == "run_stopped") {
    return RunStopped{t_ns, m.run_time_s > 0 ? std::optional<double>(m.run_time_s) : std::nullopt};
  }
  if (m.event == "round_set") return RoundSet{t_ns, m.round};
  if (m.event == "tick") {
    const bool this_run =
        state.run_active && m.trial_id == state.trial_id && m.run == state.run && !m.draw.empty();
    return Tick{t_ns, this_run ? std::optional<double>(m.run_time_s) : std::nullopt};
  }
  return std::nullopt;
}

// The clock's ticks carry the draw during a run, so a referee that started
// (with an empty journal) after the run began learns the run from them. Only
// a run it has never seen: a finished one is never restarted.
std::optional<ChangeBody> missed_run(const proto::ClockRun& m, std::int64_t t_ns,
                                     const State& state) {
  if (m.event != "tick" || m.draw.empty() || m.run <= 0) return std::nullopt;
  const bool seen = m.trial_id == state.trial_id && m.run <= state.run;
  if (seen) return std::nullopt;
  const auto began = t_ns - static_cast<std::int64_t>(m.run_time_s * 1e9);
  return RunStarted{began, m.trial_id, m.round, m.run, m.draw, m.team, draw_seed(m), m.rehearsal};
}

namespace {

void upsert(std::vector<RunRecord>& runs, const RunRecord& r) {
  auto it = std::find_if(runs.begin(), runs.end(), [&](const RunRecord& x) {
    return x.trial_id == r.trial_id && x.round == r.round && x.run == r.run;
  });
  if (it == runs.end())
    runs.push_back(r);
  else
    *it = r;
}

// One line of a tap recording, any topic.
struct TapLine {
  std::int64_t recv_ns = 0;
  std::string topic;
  Json msg;
  std::size_t order = 0;  // the line's place, for a stable merge
};

std::optional<TapLine> tap_line(const std::string& line, std::size_t order) {
  auto doc = Json::parse(line, nullptr, false);
  if (!doc.is_object() || !doc.contains("recv_ns") || !doc["recv_ns"].is_number_integer() ||
      !doc.contains("topic") || !doc["topic"].is_string() || !doc.contains("msg"))
    return std::nullopt;
  return TapLine{doc["recv_ns"].get<std::int64_t>(), doc["topic"].get<std::string>(),
                 std::move(doc["msg"]), order};
}

// What the live referee said of each run: its run_stopped events, corrected
// by the manual changes made after a run stopped (as the journal records).
class LiveRuns {
 public:
  void event(const proto::RefereeEvent& e) {
    if (e.type == "run_started") {
      active_ = true;
    } else if (e.type == "run_stopped" && e.detail.is_object()) {
      active_ = false;
      RunRecord r;
      r.trial_id = e.detail.value("trial_id", std::int64_t{0});
      r.round = e.detail.value("round", 1);
      r.run = e.detail.value("run", 0);
      r.score = e.detail.value("score", 0);
      r.delivered = e.detail.value("delivered", 0);
      r.time_s = e.detail.value("time_s", 0.0);
      r.team = e.detail.value("team", "");
      upsert(runs_, r);
      last_ = r;
    } else if (e.type == "manual_score" && !active_ && last_ && e.detail.is_object()) {
      last_->score = e.detail.value("score_after", last_->score);
      upsert(runs_, *last_);
    }
  }
  const std::vector<RunRecord>& runs() const { return runs_; }

 private:
  bool active_ = false;
  std::optional<RunRecord> last_;
  std::vector<RunRecord> runs_;
};

}  // namespace

std::optional<std::string> RunCollector::apply(const Change& change) {
  auto applied = referee::apply(state_, change, context_);
  if (applied.rejected) return applied.rejected;
  state_ = std::move(applied.state);
  for (const auto& e : applied.events) events_.push_back(to_proto(e));
  const bool settled = std::any_of(applied.events.begin(), applied.events.end(),
                                   [](const Event& e) { return settles_run(e.type()); });
  if (settled && state_.last_run && !state_.run_active) upsert(runs_, *state_.last_run);
  return std::nullopt;
}

Rescored rescore_recording(const std::vector<std::string>& lines, const Context& context) {
  Rescored out;
  std::vector<TapLine> record;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].find_first_not_of(" \t\r\n") == std::string::npos) continue;
    auto line = tap_line(lines[i], i);
    if (!line) {
      ++out.bad_lines;
      if (out.errors.size() < 10)
        out.errors.push_back("line " + std::to_string(i + 1) +
                             ": not a raf-tap line {recv_ns, topic, msg}");
      continue;
    }
    record.push_back(std::move(*line));
  }
  // One time line: every tap of the recording stamps with the same host's clock.
  std::stable_sort(record.begin(), record.end(), [](const TapLine& a, const TapLine& b) {
    return a.recv_ns != b.recv_ns ? a.recv_ns < b.recv_ns : a.order < b.order;
  });
  // The timings the live referee ran with, from its run_started events.
  Rules rules = context.rules;
  for (const auto& l : record) {
    if (l.topic != proto::RefereeEvent::kTopic || l.msg.value("type", "") != "run_started")
      continue;
    const Json detail = l.msg.value("detail", Json::object());
    if (!detail.is_object()) continue;
    const Json delay = detail.value("machine_processing_delay_s", Json());
    const Json dwell = detail.value("placement_dwell_s", Json());
    if (delay.is_number() && dwell.is_number()) {
      rules.machine_processing_delay_s = delay.get<double>();
      rules.placement_dwell_s = dwell.get<double>();
      out.timings_from_record = true;
      break;
    }
  }
  const Context in_force{context.field, rules};
  RunCollector collector(in_force);
  LiveRuns live;
  CameraClocks cameras;
  const auto bad = [&](const TapLine& l, const std::string& why) {
    ++out.bad_lines;
    if (out.errors.size() < 10)
      out.errors.push_back("line " + std::to_string(l.order + 1) + " (" + l.topic + "): " + why);
  };
  for (const auto& l : record) {
    const std::string body = l.msg.dump();
    if (l.topic == proto::Detections::kTopic) {
      auto d = proto::decode<proto::Detections>(body);
      if (!d) {
        bad(l, d.error().message);
        continue;
      }
      ++out.frames;
      for (auto& frame : cameras.admit(*d, l.recv_ns).frames)
        (void)collector.apply(Change{"replay", std::move(frame)});
    } else if (l.topic == proto::ClockRun::kTopic) {
      auto c = proto::decode<proto::ClockRun>(body);
      if (!c) {
        bad(l, c.error().message);
        continue;
      }
      ++out.clock_messages;
      if (auto missed = missed_run(*c, l.recv_ns, collector.state()))
        (void)collector.apply(Change{"replay", std::move(*missed)});
      if (auto change = clock_change(*c, l.recv_ns, collector.state()))
        (void)collector.apply(Change{"replay", std::move(*change)});
    } else if (l.topic == proto::RefereeEvent::kTopic) {
      auto e = proto::decode<proto::RefereeEvent>(body);
      if (!e) {
        bad(l, e.error().message);
        continue;
      }
      live.event(*e);
      // An operator's change is part of the record, with who and why.
      if (e->type == "manual_score") {
        ++out.manual_changes;
        const std::string by = e->detail.value("by", "");
        (void)collector.apply(
            Change{"replay", ManualScore{l.recv_ns, e->points, e->reason.value_or(""), by}});
      }
    }
  }
  out.live = live.runs();
  out.rescored = collector.runs();
  return out;
}

std::vector<RunRecord> rescore_changes(const std::vector<Change>& changes, const Context& context) {
  RunCollector collector(context);
  for (const auto& c : changes) (void)collector.apply(c);
  return collector.runs();
}

bool RunComparison::same() const {
  return live && rescored && live->score == rescored->score &&
         live->delivered == rescored->delivered && std::abs(live->time_s - rescored->time_s) < 0.1;
}

std::vector<RunComparison> compare_runs(const std::vector<RunRecord>& live,
                                        const std::vector<RunRecord>& rescored) {
  std::map<std::tuple<std::int64_t, int, int>, RunComparison> by_run;
  for (const auto& r : live) {
    auto& c = by_run[{r.trial_id, r.round, r.run}];
    c.trial_id = r.trial_id;
    c.round = r.round;
    c.run = r.run;
    c.live = r;
  }
  for (const auto& r : rescored) {
    auto& c = by_run[{r.trial_id, r.round, r.run}];
    c.trial_id = r.trial_id;
    c.round = r.round;
    c.run = r.run;
    c.rescored = r;
  }
  std::vector<RunComparison> out;
  for (auto& [key, c] : by_run) out.push_back(std::move(c));
  return out;
}

Json comparisons_to_json(const std::vector<RunComparison>& runs) {
  const auto result = [](const std::optional<RunRecord>& r) -> Json {
    if (!r) return nullptr;
    return {
        {"score", r->score}, {"delivered", r->delivered}, {"time_s", r->time_s}, {"team", r->team}};
  };
  Json out = Json::array();
  for (const auto& c : runs) {
    out.push_back({{"trial_id", c.trial_id},
                   {"round", c.round},
                   {"run", c.run},
                   {"live", result(c.live)},
                   {"rescored", result(c.rescored)},
                   {"same", c.same()}});
  }
  return out;
}

std::string comparisons_to_text(const std::vector<RunComparison>& runs) {
  std::ostringstream o;
  const auto text = [](const std::optional<RunRecord>& r) {
    if (!r) return std::string("(none)");
    char buf[96];
    std::snprintf(buf, sizeof buf, "score %d, delivered %d, %.1f s", r->score, r->delivered,
                  r->time_s);
    return std::string(buf);
  };
  for (const auto& c : runs) {
    o << "trial " << c.trial_id << " round " << c.round << " run " << c.run << ": live "
      << text(c.live) << "; re-scored " << text(c.rescored);
    if (c.same()) {
      o << "  same\n";
      continue;
    }
    o << "  DIFFERENT";
    if (c.live && c.rescored) {
      o << " (score " << std::showpos << c.rescored->score - c.live->score << ", delivered "
        << c.rescored->delivered - c.live->delivered << std::noshowpos << ")";
    }
    o << "\n";
  }
  if (runs.empty()) o << "no finished run in the record\n";
  return o.str();
}

}  // namespace raf::referee
