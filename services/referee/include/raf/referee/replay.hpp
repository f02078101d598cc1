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

// A detections message (live or recorded) as the engine's change at `t_ns`,
// the referee's time of the frame (the camera's stamp mapped, see
// camera_clocks.hpp): invalid observations are left out.
DetectionsFrame to_frame(const proto::Detections& detections, std::int64_t t_ns);

// One recorded line: the detections payload as `raf-camera --jsonl` writes it
// (schema, seq and stamp_ns may be missing: they are recording details), or
// a `raf-tap` line {"recv_ns", "topic", "msg"} whose receive time is kept.
struct RecordedFrame {
  proto::Detections detections;
  std::optional<std::int64_t> recv_ns;  // when the recorder received it (its clock)
};
Result<RecordedFrame> parse_detections_line(const std::string& line);

struct ReplayResult {
  State state;
  std::vector<proto::RefereeEvent> events;
  int frames = 0;
  int bad_lines = 0;
  std::vector<std::string> errors;          // the first few bad lines, with their numbers
  std::vector<proto::CameraClock> cameras;  // dropped frames, steps of the cameras' clocks
};

// Starts a trial and a run at the first frame, applies every frame, stops the
// run at the last one. Frames go through the same mapping of the cameras'
// stamps as live: the receive time is the recorder's when the lines carry it;
// otherwise it stands in from the arrival order and each camera's own frame
// counter at the recording's frame period, so that a stamp that jumps cannot
// move the match's time either.
ReplayResult replay(const std::vector<std::string>& lines, int round,
                    const std::vector<proto::DrawnPart>& draw, const Context& context);

// The printed form: the referee state JSON plus "events".
Json replay_report(const ReplayResult& result);

}  // namespace raf::referee
