// Offline re-scoring: recorded detections (JSON lines as `raf-camera --jsonl`
// writes them) through the rules engine. Pure: the caller reads the file.
#pragma once

#include <string>
#include <vector>

#include "raf/proto/detections.hpp"
#include "raf/referee/engine.hpp"

namespace raf::referee {

// "40:B,41:G,42:G,43:R" -> the draw, slots numbered in the order given.
Result<std::vector<proto::DrawnPart>> parse_parts_spec(const std::string& spec);

// A detections message (live or recorded) as the engine's change: invalid
// observations are left out; the capture stamp is the time (stamp_ns when
// the capture stamp is missing).
DetectionsFrame to_frame(const proto::Detections& detections);

// One JSON line: the detections payload; schema, seq and stamp_ns may be
// missing (they are recording details), the rest is validated.
Result<proto::Detections> parse_detections_line(const std::string& line);

struct ReplayResult {
  State state;
  std::vector<proto::RefereeEvent> events;
  int frames = 0;
  int bad_lines = 0;
  std::vector<std::string> errors;  // the first few bad lines, with their numbers
};

// Starts a trial and a run at the first frame, applies every frame, stops the
// run at the last one.
ReplayResult replay(const std::vector<std::string>& lines, int round,
                    const std::vector<proto::DrawnPart>& draw, const Context& context);

// The printed form: the referee state JSON plus "events".
Json replay_report(const ReplayResult& result);

}  // namespace raf::referee
