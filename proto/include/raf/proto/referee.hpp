// raf.referee.state/1 (topic "referee.state") and raf.referee.event/1 (topic
// "referee.event"), published by raf-referee.
#pragma once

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
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(PartState, id, initial_type, type, state, color,
                                                x_mm, y_mm, zone, arrival_s, points)

struct RunSummary {
  int round = 0;
  int run = 0;
  int score = 0;
  int delivered = 0;
  double time_s = 0;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RunSummary, round, run, score, delivered, time_s)

struct RefereeState {
  static inline const SchemaId kSchema{"raf.referee.state", 1};
  static inline const std::string kTopic = "referee.state";
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  int round = 1;
  std::int64_t trial_id = 0;
  bool trial_active = false;
  int run = 0;
  bool run_active = false;
  double run_time_s = 0;
  int score = 0;
  int manual_adjustment = 0;
  int delivered = 0;
  std::vector<PartState> parts;
  std::vector<RunSummary> best_runs;  // best run per round so far
  std::optional<double> camera_reprojection_error_px;
  std::optional<std::int64_t> last_t_capture_ns;  // capture stamp of the frame that caused this
  std::uint64_t journal_seq = 0;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RefereeState, seq, stamp_ns, round, trial_id,
                                                trial_active, run, run_active, run_time_s, score,
                                                manual_adjustment, delivered, parts, best_runs,
                                                camera_reprojection_error_px, last_t_capture_ns,
                                                journal_seq)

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
