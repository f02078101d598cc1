// The hard simulated set (config/scenarios/hard-binned.json under several
// camera poses and seeds) and how a detector is scored on it: found rate of
// the visible part markers whose cells are >= 3 px, and false ids. Shared by
// tests/camera/test_rescue_accuracy.cpp and bench/camera/bench_rescue.cpp.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "raf/camera/marker_detector.hpp"
#include "raf/json_file.hpp"
#include "raf/sim/field_sim.hpp"

namespace raf::camera::hard {

// Camera poses of the set: the scenario's own (the far end of the field)
// and three higher ones that see many markers of 22-30 px nearly face on
// (cells >= 3 px), each with its own seed.
struct Pose {
  std::array<double, 3> eye, target;
  int seed;
};
inline const std::vector<Pose>& poses() {
  static const std::vector<Pose> p = {
      {{-950, 650, 1450}, {350, -250, 0}, 12},  // over the incoming corner, down the field
      {{-300, -200, 2100}, {100, 0, 0}, 13},    // high, nearly overhead
      {{400, 300, 2300}, {0, -100, 0}, 14},
      {{-700, 0, 1900}, {250, 0, 0}, 15},  // high at one end
  };
  return p;
}

inline Result<sim::Scenario> scenario(const std::filesystem::path& config, const Pose& pose) {
  auto base = sim::Scenario::load(config / "scenarios" / "hard-binned.json", config);
  if (!base) return base.error();
  Json j = base->json();
  j["camera"]["eye_mm"] = pose.eye;
  j["camera"]["target_mm"] = pose.target;
  j["seed"] = pose.seed;
  return sim::Scenario::from_json(j, "hard-binned.json (pose)", config);
}

inline double area(const std::array<cv::Point2d, 4>& q) {
  double s = 0;
  for (int i = 0; i < 4; ++i) s += q[i].x * q[(i + 1) % 4].y - q[(i + 1) % 4].x * q[i].y;
  return std::abs(s) / 2;
}

// Every cell at least 3 px across in both directions of the marker: the
// quad at least 3 * cells high over each of its sides (area / side).
inline bool measurable(const std::array<cv::Point2d, 4>& q, int cells) {
  const double a = area(q);
  for (int i = 0; i < 4; ++i)
    if (a / cv::norm(q[i] - q[(i + 1) % 4]) < 3.0 * cells) return false;
  return true;
}

inline cv::Point2d centre(const std::array<cv::Point2d, 4>& q) {
  return (q[0] + q[1] + q[2] + q[3]) * 0.25;
}

inline double side(const std::array<cv::Point2d, 4>& q) {
  double s = 0;
  for (int i = 0; i < 4; ++i) s += cv::norm(q[i] - q[(i + 1) % 4]);
  return s / 4;
}

struct Score {
  int measurable = 0, found = 0;  // visible part markers with cells >= 3 px
  int detections = 0, false_ids = 0;
  double rate() const { return measurable ? double(found) / measurable : 0; }
};

// Scores one frame's detections against its truth: a part counts as found
// when a detection of its id has its centre within half a marker of the
// truth; a detection is a false id when no marker of that id (part or field)
// is within half a marker of it.
inline void score(const sim::FrameTruth& truth, const std::vector<DetectedMarker>& found, int cells,
                  Score& s) {
  struct Known {
    int id;
    cv::Point2d c;
    double side;
  };
  std::vector<Known> known;
  for (const auto& p : truth.parts)
    known.push_back({p.id, centre(p.corners_px), side(p.corners_px)});
  for (const auto& m : truth.markers)
    known.push_back({m.id, centre(m.corners_px), side(m.corners_px)});
  auto near = [&](const DetectedMarker& d, int id, cv::Point2d c, double size) {
    const cv::Point2d dc = (cv::Point2d(d.corners[0]) + cv::Point2d(d.corners[1]) +
                            cv::Point2d(d.corners[2]) + cv::Point2d(d.corners[3])) *
                           0.25;
    return d.id == id && cv::norm(dc - c) < 0.5 * size;
  };
  for (const auto& p : truth.parts) {
    if (!p.visible || !measurable(p.corners_px, cells)) continue;
    ++s.measurable;
    const bool hit = std::any_of(found.begin(), found.end(), [&](const DetectedMarker& d) {
      return near(d, p.id, centre(p.corners_px), side(p.corners_px));
    });
    s.found += hit;
  }
  for (const auto& d : found) {
    ++s.detections;
    const bool right = std::any_of(known.begin(), known.end(),
                                   [&](const Known& k) { return near(d, k.id, k.c, k.side); });
    s.false_ids += !right;
  }
}

// The detector's full search on every frame, with and without the rescue:
// what reading rejected candidates again adds and costs.
struct FullSearches {
  static DetectorSettings settings(bool rescue, int max_width) {
    DetectorSettings s;
    s.tracking = false;
    s.rescue = rescue;
    s.full_search_max_width = max_width;
    return s;
  }
  explicit FullSearches(const cv::Ptr<cv::aruco::Dictionary>& dict,
                        int max_width = DetectorSettings{}.full_search_max_width)
      : with(dict, settings(true, max_width)), without(dict, settings(false, max_width)) {}
  MarkerDetector with, without;
};

// Plain cv::aruco::detectMarkers (default parameters) on the whole frame.
inline std::vector<DetectedMarker> plain_detect(const cv::Mat& gray,
                                                const cv::Ptr<cv::aruco::Dictionary>& dict) {
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(gray, dict, corners, ids);
  std::vector<DetectedMarker> out(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) {
    out[i].id = ids[i];
    for (int c = 0; c < 4; ++c) out[i].corners[std::size_t(c)] = corners[i][std::size_t(c)];
  }
  return out;
}

}  // namespace raf::camera::hard
