// Scripted matches for the referee's tests: parts moved along straight lines
// and held still, sampled as camera frames (10 Hz of match time, a little
// deterministic jitter like a smoothed camera's), so that the same script
// drives the rules engine directly, a JSONL file through --replay, and the
// live socket. A live test may play the match faster: `frame_s` is the stamp
// step of one frame (the referee's dwell and delay scaled with it).
#pragma once

#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "raf/proto/detections.hpp"

namespace raf::test {

struct Point {
  double x = 0, y = 0;
};

// Named places on the shipped field (config/field.json), parts' centres.
inline Point place(const std::string& name) {
  static const std::map<std::string, Point> places = {
      {"in1", {-695, 535}},    {"in2", {-545, 535}},      {"in3", {-395, 535}},
      {"in4", {-245, 535}},    {"out1", {245, -535}},     {"out2", {395, -535}},
      {"out3", {545, -535}},   {"out4", {695, -535}},     {"A1_in", {-402.5, 0}},
      {"A1_out", {-292.5, 0}}, {"A2_in", {-402.5, -150}}, {"B1_in", {293, 150}},
      {"B1_out", {403, 150}},  {"B2_in", {293, 0}},       {"B2_out", {403, 0}},
      {"field", {0, 300}},     {"east", {800, -515}},     {"west", {100, -515}}};
  return places.at(name);
}

class Script {
 public:
  static constexpr double kFrameS = 0.1;

  explicit Script(std::int64_t t0_ns, std::map<int, std::string> start, double frame_s = kFrameS)
      : t_ns_(t0_ns), t0_ns_(t0_ns), step_ns_(static_cast<std::int64_t>(frame_s * 1e9)) {
    for (const auto& [id, where] : start) pos_[id] = place(where);
  }

  // Moves one part to `to` at `speed_mm_s`, one frame per kFrameS.
  Script& move(int id, const std::string& to, double speed_mm_s = 600) {
    return move_to(id, place(to), speed_mm_s);
  }
  Script& move_to(int id, Point to, double speed_mm_s = 600) {
    const Point from = pos_.at(id);
    const double dist = std::hypot(to.x - from.x, to.y - from.y);
    const int steps = std::max(1, static_cast<int>(std::ceil(dist / (speed_mm_s * kFrameS))));
    for (int i = 1; i <= steps; ++i) {
      const double f = static_cast<double>(i) / steps;
      pos_[id] = {from.x + f * (to.x - from.x), from.y + f * (to.y - from.y)};
      frame();
    }
    return *this;
  }
  // Everything stays still for `seconds`.
  Script& hold(double seconds) {
    const int n = static_cast<int>(std::lround(seconds / kFrameS));
    for (int i = 0; i < n; ++i) frame();
    return *this;
  }

  const std::vector<proto::Detections>& frames() const { return frames_; }
  std::int64_t end_ns() const { return t_ns_; }
  double elapsed_s() const { return (t_ns_ - t0_ns_) / 1e9; }

  std::vector<std::string> jsonl() const {
    std::vector<std::string> lines;
    for (const auto& f : frames_) lines.push_back(proto::encode(f));
    return lines;
  }

 private:
  void frame() {
    t_ns_ += step_ns_;
    proto::Detections d;
    d.seq = frames_.size() + 1;
    d.stamp_ns = t_ns_;
    d.t_capture_ns = t_ns_;
    d.camera_id = "test";
    d.frame = static_cast<std::int64_t>(frames_.size());
    d.pose_valid = true;
    for (const auto& [id, p] : pos_) {
      proto::PartObservation o;
      o.id = id;
      o.x_mm = p.x + jitter();
      o.y_mm = p.y + jitter();
      o.z_mm = 65;
      o.smoothing = "stationary";
      d.parts.push_back(o);
    }
    frames_.push_back(std::move(d));
  }
  // +-3 mm, deterministic.
  double jitter() {
    lcg_ = lcg_ * 6364136223846793005ULL + 1442695040888963407ULL;
    return (static_cast<double>(lcg_ >> 40) / static_cast<double>(1ULL << 24) - 0.5) * 6.0;
  }

  std::int64_t t_ns_;
  std::int64_t t0_ns_;
  std::int64_t step_ns_;
  std::map<int, Point> pos_;
  std::vector<proto::Detections> frames_;
  std::uint64_t lcg_ = 12345;
};

inline const std::map<int, std::string> kStartSlots = {
    {40, "in1"}, {41, "in2"}, {42, "in3"}, {43, "in4"}};

// The paper's round-3 draw: 1 blue + 2 green + 1 red.
inline const char* kRound3Parts = "40:B,41:G,42:G,43:R";

// Every part along its whole route for round 3, first half (up to and
// including the red part's first machine) and second half, so that a test
// can stop in between. `delay_s` is the machine processing delay in use.
inline void round3_first_half(Script& s, double delay_s) {
  s.hold(0.5);
  s.move(40, "out1").hold(1.5);             // blue delivered: 1
  s.move(41, "B1_in").hold(1.5 + delay_s);  // green at B: 1, becomes blue
  s.move(43, "A1_in").hold(1.5 + delay_s);  // red at A: 1, becomes green
}
inline void round3_second_half(Script& s, double delay_s) {
  s.move(41, "B1_out").move(41, "out2").hold(1.5);             // blue delivered: 1 (41 total 2)
  s.move(42, "B2_in").hold(1.5 + delay_s);                     // green at B: 1
  s.move(42, "B2_out").move(42, "out3").hold(1.5);             // delivered: 1 (42 total 2)
  s.move(43, "A1_out").move(43, "B1_in").hold(1.5 + delay_s);  // green at B: 1
  s.move(43, "B1_out").move(43, "out4").hold(1.5);             // delivered: 1 (43 total 3)
}

}  // namespace raf::test
