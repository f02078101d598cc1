// raf.referee.state/1 (topic "referee.state") and raf.referee.event/1 (topic
// "referee.event"), published by raf-referee.
#pragma once

#include <array>
#include <vector>

#include "raf/proto/codec.hpp"

namespace raf::proto {

struct PartState {
  int id = 0;
  std::string initial_type;  // "R", "G", "B": what the draw gave
  std::string type;          // current type
  std::string state;         // "Unassigned", "OnField", "OnProcess", "Done"
  std::string color;         // "Red", "Green", "Blue", "White"
  std::optional<double> x_mm, y_mm;
  std::optional<std::string> zone;
  std::optional<double> arrival_s;  // run time of delivery
  int points = 0;
  // The referee's track of the part (several cameras fused), when it has one:
  // velocity, the position's covariance [xx, xy, yy] and the cameras in it.
  std::optional<double> vx_mm_s, vy_mm_s;
  std::optional<std::array<double, 3>> cov_mm2;
  std::optional<std::vector<std::string>> seen_by;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(PartState, id, initial_type, type, state, color,
                                                x_mm, y_mm, zone, arrival_s, points, vx_mm_s,
                                                vy_mm_s, cov_mm2, seen_by)

struct RunSummary {
  int round = 0;
  int run = 0;
  int score = 0;
  int delivered = 0;
  double time_s = 0;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RunSummary, round, run, score, delivered, time_s)

// One camera's clock as the referee sees it (from the stream of its frames).
struct CameraClock {
  std::string camera_id;
  // The camera's clock minus the referee host's wall clock, on the fastest
  // path seen recently (positive: the camera is ahead); null before a frame.
  std::optional<double> offset_s;
  double jitter_ms = 0;  // RFC 3550 interarrival jitter
  double age_ms = 0;     // the last frame's age at its receipt, against the fastest path
  std::uint64_t frames = 0;
  std::uint64_t dropped_future = 0;  // stamped in the future: dropped
  std::uint64_t dropped_stale = 0;   // older than the bound: dropped
  std::uint64_t offset_jumps = 0;    // steps of the camera's clock (offset re-anchored)
  std::optional<double> last_jump_s;
  std::optional<std::string> warning;
  // Its place in the fusion of several cameras: "used", "set_aside" (its
  // sightings unused: knocked, or disagreeing with the others) or "silent".
  std::optional<std::string> fusion;
  std::optional<std::string> set_aside_reason;
  std::uint64_t frames_set_aside = 0;
  std::uint64_t times_set_aside = 0;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(CameraClock, camera_id, offset_s, jitter_ms, age_ms,
                                                frames, dropped_future, dropped_stale, offset_jumps,
                                                last_jump_s, warning, fusion, set_aside_reason,
                                                frames_set_aside, times_set_aside)

// The frame that caused a state: the camera's own numbering, not a time.
struct FrameRef {
  std::string camera_id;
  std::int64_t frame = 0;
  bool operator==(const FrameRef&) const = default;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(FrameRef, camera_id, frame)

struct RefereeState {
  static inline const SchemaId kSchema{"raf.referee.state", 1};
  static inline const std::string kTopic = "referee.state";
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  int round = 1;
  std::int64_t trial_id = 0;
  bool trial_active = false;
  std::string team;  // the trial's team (teams.json id); "" when none was given
  int run = 0;
  bool run_active = false;
  double run_time_s = 0;
  int score = 0;
  int manual_adjustment = 0;
  int delivered = 0;
  std::vector<PartState> parts;
  std::vector<RunSummary> best_runs;  // best run per round so far
  std::optional<double> camera_reprojection_error_px;
  std::optional<FrameRef> last_frame;  // the last frame applied
  std::uint64_t journal_seq = 0;
  std::vector<CameraClock> cameras;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RefereeState, seq, stamp_ns, round, trial_id,
                                                trial_active, run, run_active, run_time_s, score,
                                                manual_adjustment, delivered, parts, best_runs,
                                                camera_reprojection_error_px, last_frame,
                                                journal_seq, cameras, team)

struct RefereeEvent {
  static inline const SchemaId kSchema{"raf.referee.event", 1};
  static inline const std::string kTopic = "referee.event";
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  std::string type;  // e.g. "placement", "processed", "delivered", "manual_score", "run_started"
  double run_time_s = 0;
  std::optional<int> part_id;
  std::optional<std::string> zone;
  int points = 0;
  std::optional<std::string> reason;
  Json detail = Json::object();
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RefereeEvent, seq, stamp_ns, type, run_time_s,
                                                part_id, zone, points, reason, detail)

}  // namespace raf::proto
