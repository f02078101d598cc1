// Where frames come from. Every source gives frames with a capture time and
// a frame number; the live service retries a failed source with back-off.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "raf/intrinsics_cv.hpp"
#include "raf/result.hpp"

namespace raf::camera {

struct Frame {
  cv::Mat image;
  std::int64_t frame = 0;
  std::int64_t t_capture_ns = 0;
  std::string name;  // the file's name for image folders, else empty
};

enum class ReadStatus {
  Ok,       // a frame
  Skipped,  // this frame is bad (corrupt file, incomplete buffer): see error(); go on
  Timeout,  // nothing yet; try again
  End,      // a finite source is exhausted
  Failed,   // the device is gone: see error(); reopen with back-off
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual std::string describe() const = 0;
  // Opens (or reopens after a failure); the error says what to do about it.
  virtual Status open() = 0;
  // Waits at most timeout_ms.
  virtual ReadStatus read(Frame& frame, int timeout_ms) = 0;
  virtual std::string error() const { return error_; }
  // Intrinsics known to the source itself (the simulator), if any.
  virtual std::optional<Intrinsics> intrinsics() const { return std::nullopt; }
  std::int64_t dropped() const { return dropped_; }

 protected:
  std::string error_;
  std::int64_t dropped_ = 0;
};

}  // namespace raf::camera
