// The camera service without its sockets: a frame source into the pipeline,
// out as detections and camera.status messages to an Output. raf-camera's
// main publishes them (or writes JSON lines); tests drive it in-process with
// a ManualTime and collect them.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "raf/camera/frame_source.hpp"
#include "raf/camera/pipeline.hpp"
#include "raf/proto/detections.hpp"
#include "raf/result.hpp"
#include "raf/time_source.hpp"

namespace raf::camera {

// Tests only: every stamp this camera makes moved as by a host clock that is
// off (and steps by NTP at a given frame), so that tests can show that no
// receiver takes a camera's clock for its own.
struct TestStampShift {
  double offset_s = 0, step_s = 0;
  std::int64_t step_at_frame = -1;
  bool active() const { return offset_s != 0 || step_at_frame >= 0; }
  double seconds(std::int64_t frame) const;
  std::int64_t ns(std::int64_t frame) const;
};

// Where the service's messages go.
class Output {
 public:
  virtual ~Output() = default;
  virtual void detections(const proto::Detections& d) = 0;
  virtual void status(const proto::CameraStatus& s) = 0;
};

// What one step of the live loop did, and what the loop should do next.
struct Step {
  enum class Kind {
    Frame,    // a frame went out
    Nothing,  // no frame this time (a timeout, a bad frame skipped)
    Retry,    // the source is not open: wait retry_in_ms, then step again
    Ended,    // a finite source is exhausted
  };
  Kind kind = Kind::Nothing;
  std::int64_t retry_in_ms = 0;
  std::string warning;  // a bad frame passed over, a source that failed: for the log
};

class CameraService {
 public:
  CameraService(std::unique_ptr<FrameSource> source, std::unique_ptr<CameraPipeline> pipeline,
                std::string camera_id, const TimeSource& time, TestStampShift shift = {});

  // Live: opens the source when it is closed (with a growing back-off after
  // a failure), reads one frame, processes and emits it; a status once a
  // second of steady time and on every change of the source's state. An
  // error is returned only for what a retry cannot mend (intrinsics that do
  // not fit the frames).
  Result<Step> step(Output& out, int read_timeout_ms = 100);

  // Offline: opens once and processes the next frame; a source that fails
  // is an error, a bad frame is passed over with a warning. No statuses.
  Result<Step> step_offline(Output& out);

  std::int64_t frames() const { return frames_; }
  const FrameSource& source() const { return *source_; }

 private:
  Status intrinsics_fit(cv::Size size);
  Result<Step> process(Output& out, const Frame& frame);
  void emit_status(Output& out, bool ok, const std::string& message,
                   std::optional<std::int64_t> retry_in_ms = std::nullopt);

  // The last frame's age at publication in this camera's own clock, and its
  // RFC 3550 jitter (for camera.status).
  struct CaptureAge {
    std::optional<double> last_ms;
    double jitter_ms = 0;
    void add(std::int64_t age_ns);
  };

  std::unique_ptr<FrameSource> source_;
  std::unique_ptr<CameraPipeline> pipeline_;
  std::string camera_id_;
  const TimeSource& time_;
  TestStampShift shift_;
  CaptureAge age_;
  bool open_ = false;
  std::int64_t backoff_ms_ = 100;
  std::int64_t next_status_mono_ns_ = 0;
  std::int64_t last_frame_ = 0;
  std::int64_t frames_ = 0, skipped_ = 0;
  std::uint64_t status_seq_ = 0;
  cv::Size checked_size_, checked_for_;
};

}  // namespace raf::camera
