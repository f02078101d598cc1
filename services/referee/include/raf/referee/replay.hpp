// Offline re-scoring: recorded detections (JSON lines as `raf-camera --jsonl`
// writes them) through the rules engine. Pure: the caller reads the file.
#pragma once

#include <string>
#include <vector>

#include "raf/proto/clock.hpp"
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

// ---- Re-scoring whole trials from the record -------------------------------

// A clock.run message at `t_ns` (the referee's time of it) as the engine's
// change (nothing for an unknown event). Shared by the live service and the
// re-scoring, so that both follow the clock the same way.
std::optional<ChangeBody> clock_change(const proto::ClockRun& message, std::int64_t t_ns,
                                       const State& state);
// A run the state never saw start, from a tick (ticks carry the draw during
// a run): applied before the tick's own change.
std::optional<ChangeBody> missed_run(const proto::ClockRun& message, std::int64_t t_ns,
                                     const State& state);

// Applies changes one by one and keeps each finished run's record as the
// journal does (a stop or a later manual change settles it).
class RunCollector {
 public:
  explicit RunCollector(const Context& context) : context_(context) {}
  // The change's rejection, if any (the state is then unchanged).
  std::optional<std::string> apply(const Change& change);
  const State& state() const { return state_; }
  const std::vector<RunRecord>& runs() const { return runs_; }
  const std::vector<proto::RefereeEvent>& events() const { return events_; }

 private:
  const Context& context_;
  State state_;
  std::vector<RunRecord> runs_;
  std::vector<proto::RefereeEvent> events_;
};

struct Rescored {
  std::vector<RunRecord> live;      // what the referee gave at the time
  std::vector<RunRecord> rescored;  // what the rules give now
  int frames = 0, clock_messages = 0, manual_changes = 0, bad_lines = 0;
  // The machine delay and dwell came from the referee's run_started events
  // (else the context's rules were used).
  bool timings_from_record = false;
  std::vector<std::string> errors;  // the first few bad lines
};

// A recording as raf-tap writes it (lines {"recv_ns", "topic", "msg"}, the
// files of several taps together in any order): the detections, the
// clock's trials, rounds, draws and run starts and stops (clock.run), and
// the operators' manual changes (referee.event manual_score, with who and
// why) are merged in the recorder's time and re-scored; the live results
// are the referee's own run_stopped and manual_score events in the same
// recording, and so are the timings in force (machine delay, dwell: the
// referee's run_started events say them).
Rescored rescore_recording(const std::vector<std::string>& lines, const Context& context);

// The journal's changes (in order), re-applied from an empty state.
std::vector<RunRecord> rescore_changes(const std::vector<Change>& changes, const Context& context);

struct RunComparison {
  std::int64_t trial_id = 0;
  int round = 1;
  int run = 0;
  std::optional<RunRecord> live, rescored;
  // Score, parts delivered and time (to 0.1 s) agree.
  bool same() const;
};
std::vector<RunComparison> compare_runs(const std::vector<RunRecord>& live,
                                        const std::vector<RunRecord>& rescored);
Json comparisons_to_json(const std::vector<RunComparison>& runs);
std::string comparisons_to_text(const std::vector<RunComparison>& runs);

}  // namespace raf::referee
