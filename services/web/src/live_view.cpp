#include "raf/web/live_view.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <map>

namespace raf::web {

namespace {

constexpr double kNsPerS = 1e9;

std::size_t index_of(Source s) {
  return static_cast<std::size_t>(s);
}

// The IWP letters in slot order, from the draw of a run start.
std::string incoming_letters(const std::vector<proto::DrawnPart>& draw) {
  std::map<int, std::string> by_slot;
  for (const auto& d : draw) by_slot[d.slot] = d.type;
  std::string out;
  for (const auto& [slot, type] : by_slot) out += type;
  return out;
}

Json empty_clock() {
  return Json{{"source", nullptr},
              {"round", 1},
              {"run", 0},
              {"trial_id", 0},
              {"trial_active", false},
              {"run_active", false},
              {"trial_left_s", nullptr},
              {"run_time_s", 0.0},
              {"score", nullptr},
              {"best_score", nullptr},
              {"incoming", ""},
              {"parts", Json::array()},
              {"draw", Json::array()},
              {"last_event", nullptr},
              {"stamp_ns", 0}};
}

// Run lifecycle from a clock.run event name.
void apply_lifecycle(Json& clock, const std::string& event) {
  if (event == "trial_started") {
    clock["trial_active"] = true;
    clock["run_active"] = false;
  } else if (event == "trial_stopped") {
    clock["trial_active"] = false;
    clock["run_active"] = false;
  } else if (event == "run_started") {
    clock["trial_active"] = true;
    clock["run_active"] = true;
  } else if (event == "run_stopped") {
    clock["run_active"] = false;
  }
}

Json camera_json(const proto::Detections& d) {
  Json parts = Json::array();
  for (const auto& p : d.parts)
    parts.push_back({{"id", p.id},
                     {"x_mm", p.x_mm},
                     {"y_mm", p.y_mm},
                     {"yaw_deg", p.yaw_deg},
                     {"smoothing", p.smoothing}});
  Json cam = {{"camera_id", d.camera_id},
              {"frame", d.frame},
              {"t_capture_ns", d.t_capture_ns},
              {"stamp_ns", d.stamp_ns},
              {"pose_valid", d.pose_valid},
              {"position_mm", nullptr},
              {"view_dir", nullptr},
              {"reprojection_error_px", nullptr},
              {"markers_used", nullptr},
              {"markers_rejected", nullptr},
              {"processing_ms", d.processing_ms},
              {"parts", parts}};
  if (d.camera_pose) {
    const auto& pose = *d.camera_pose;
    cam["position_mm"] = pose.position_mm;
    cam["view_dir"] = camera_view_direction(pose.rvec);
    cam["reprojection_error_px"] = pose.reprojection_error_px;
    cam["markers_used"] = pose.markers_used;
    cam["markers_rejected"] = pose.markers_rejected;
  }
  return cam;
}

}  // namespace

const char* to_string(Source source) {
  switch (source) {
    case Source::Referee:
      return "referee";
    case Source::Clock:
      return "clock";
    case Source::ClockUdp:
      return "clock_udp";
    case Source::Camera:
      return "camera";
  }
  return "?";
}

std::array<double, 3> camera_view_direction(const std::array<double, 3>& rvec) {
  Eigen::Vector3d r(rvec[0], rvec[1], rvec[2]);
  double angle = r.norm();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  if (angle > 1e-12) R = Eigen::AngleAxisd(angle, r / angle).toRotationMatrix();
  // x_cam = R x_field + t, so the camera's +z axis in field coordinates is R^T e_z.
  Eigen::Vector3d axis = R.row(2).transpose();
  return {axis.x(), axis.y(), axis.z()};
}

LiveView::LiveView(LiveViewOptions options) : options_(options) {}

SourceHealth& LiveView::touch(Source source, std::uint64_t seq, std::int64_t now_ns) {
  SourceHealth& h = health_[index_of(source)];
  h.last_mono_ns = now_ns;
  ++h.messages;
  // A lower sequence number means the publisher restarted: start counting again.
  if (h.last_seq != 0 && seq > h.last_seq + 1) h.gaps += seq - h.last_seq - 1;
  h.last_seq = seq;
  return h;
}

Update LiveView::log(Json entry) {
  events_.push_back(entry);
  while (events_.size() > options_.event_log_size) events_.pop_front();
  return {"event", std::move(entry)};
}

bool LiveView::udp_is_fresh(std::int64_t now_ns) const {
  const auto& h = health_[index_of(Source::ClockUdp)];
  return h.last_mono_ns && (now_ns - *h.last_mono_ns) < options_.udp_fresh_s * kNsPerS;
}

std::vector<Update> LiveView::on_referee_state(const proto::RefereeState& state,
                                               std::int64_t now_ns) {
  touch(Source::Referee, state.seq, now_ns);
  referee_ = proto::to_json_doc(state);
  return {{"referee", referee_}};
}

std::vector<Update> LiveView::on_referee_event(const proto::RefereeEvent& event,
                                               std::int64_t now_ns) {
  touch(Source::Referee, event.seq, now_ns);
  Json entry = event;
  entry["source"] = "referee";
  return {log(std::move(entry))};
}

std::vector<Update> LiveView::on_clock_run(const proto::ClockRun& run, std::int64_t now_ns) {
  bool udp_fresh = udp_is_fresh(now_ns);
  touch(Source::Clock, run.seq, now_ns);
  if (clock_.is_null()) clock_ = empty_clock();
  clock_["trial_id"] = run.trial_id;
  clock_["round"] = run.round;
  clock_["run"] = run.run;
  apply_lifecycle(clock_, run.event);
  if (!run.draw.empty()) {
    clock_["draw"] = run.draw;
    clock_["incoming"] = incoming_letters(run.draw);
  }
  // The datagram carries the clock's own time left; clock.run only the elapsed time.
  if (!udp_fresh) {
    clock_["source"] = "zmq";
    clock_["run_time_s"] = run.run_time_s;
    clock_["trial_left_s"] = std::max(0.0, options_.trial_duration_s - run.trial_elapsed_s);
    clock_["stamp_ns"] = run.stamp_ns;
  }
  std::vector<Update> out{clock_update()};
  if (run.event != "tick") {
    clock_["last_event"] = run.event;
    out[0] = clock_update();
    Json entry = {{"source", "clock"},           {"type", run.event},  {"seq", run.seq},
                  {"stamp_ns", run.stamp_ns},    {"round", run.round}, {"run", run.run},
                  {"run_time_s", run.run_time_s}};
    if (!run.draw.empty()) entry["draw"] = run.draw;
    out.push_back(log(std::move(entry)));
  }
  return out;
}

std::vector<Update> LiveView::on_clock_state(const proto::ClockState& state, std::int64_t now_ns) {
  touch(Source::ClockUdp, state.seq, now_ns);
  if (clock_.is_null()) clock_ = empty_clock();
  clock_["source"] = "udp";
  clock_["round"] = state.round;
  clock_["run"] = state.run;
  clock_["trial_active"] = state.trial_active;
  clock_["run_active"] = state.run_active;
  clock_["trial_left_s"] = state.trial_left_s;
  clock_["run_time_s"] = state.run_time_s;
  clock_["score"] = state.score;
  clock_["best_score"] = state.best_score;
  if (!state.incoming.empty()) clock_["incoming"] = state.incoming;
  clock_["parts"] = state.parts;
  clock_["stamp_ns"] = state.stamp_ns;
  return {clock_update()};
}

std::optional<Update> LiveView::camera_update(std::int64_t now_ns) {
  if (!camera_pending_) return std::nullopt;
  double period_ns = kNsPerS / options_.camera_rate_hz;
  if (camera_sent_ns_ && (now_ns - *camera_sent_ns_) < period_ns) return std::nullopt;
  camera_pending_ = false;
  camera_sent_ns_ = now_ns;
  return Update{"camera", camera_};
}

std::vector<Update> LiveView::on_detections(const proto::Detections& detections,
                                            std::int64_t now_ns) {
  touch(Source::Camera, detections.seq, now_ns);
  camera_ = camera_json(detections);
  camera_pending_ = true;
  if (auto u = camera_update(now_ns)) return {*u};
  return {};
}

void LiveView::on_bad_message(Source source, const std::string& error) {
  SourceHealth& h = health_[index_of(source)];
  ++h.bad;
  h.last_error = error;
}

std::vector<Update> LiveView::tick(std::int64_t now_ns) {
  std::vector<Update> out;
  if (auto u = camera_update(now_ns)) out.push_back(*u);
  return out;
}

Json LiveView::status(std::int64_t now_ns) const {
  Json sources = Json::object();
  for (Source s : {Source::Referee, Source::Clock, Source::ClockUdp, Source::Camera}) {
    const SourceHealth& h = health_[index_of(s)];
    Json age = nullptr;
    if (h.last_mono_ns) age = static_cast<double>(now_ns - *h.last_mono_ns) / kNsPerS;
    sources[to_string(s)] = {{"age_s", age},
                             {"messages", h.messages},
                             {"bad", h.bad},
                             {"gaps", h.gaps},
                             {"last_error", h.last_error}};
  }
  return {{"sources", sources}};
}

Json LiveView::snapshot(std::int64_t now_ns) const {
  Json events = Json::array();
  for (const auto& e : events_) events.push_back(e);
  return {{"referee", referee_},      {"clock", clock_},
          {"camera", camera_},        {"events", events},
          {"status", status(now_ns)}, {"trial_duration_s", options_.trial_duration_s}};
}

const SourceHealth& LiveView::health(Source source) const {
  return health_[index_of(source)];
}

}  // namespace raf::web
