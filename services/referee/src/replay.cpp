#include "raf/referee/replay.hpp"

#include <algorithm>
#include <limits>
#include <map>
#include <sstream>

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
    if (p.state == "invalid") continue;
    frame.parts.push_back({p.id, p.x, p.y});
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
