// Camera frames into the referee's time: one StampMapper per camera, and the
// frames it holds while it decides whether a camera's clock stepped. Used
// alike by the live service (receive time: the referee's monotonic clock)
// and by replay (receive time: the recording's, or a stand-in for it).
// Pure: no sockets, no clock reads.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "raf/proto/detections.hpp"
#include "raf/proto/referee.hpp"
#include "raf/referee/engine.hpp"
#include "raf/referee/stamp_mapper.hpp"

namespace raf::referee {

class CameraClocks {
 public:
  explicit CameraClocks(StampMapperSettings settings = {}, std::size_t max_cameras = 8)
      : settings_(settings), max_cameras_(max_cameras) {}

  struct Admitted {
    std::vector<DetectionsFrame> frames;  // to apply now, in order, with the referee's times
    std::vector<std::string> warnings;    // a clock step confirmed, frames dropped: for the log
    bool unknown_camera_refused = false;  // more cameras than max_cameras
  };
  // One detections message received at `recv_ns` (the referee's time).
  Admitted admit(const proto::Detections& detections, std::int64_t recv_ns);

  // Each camera's clock as the referee sees it. `wall_minus_time_ns` turns
  // the referee's time into its host's wall clock, so that offset_s says how
  // far the camera's clock is ahead of the referee host's.
  std::vector<proto::CameraClock> status(std::int64_t wall_minus_time_ns) const;

 private:
  struct Camera {
    StampMapper mapper;
    std::vector<DetectionsFrame> held;
    std::uint64_t dropped_reported = 0;
  };
  StampMapperSettings settings_;
  std::size_t max_cameras_;
  std::map<std::string, Camera> cameras_;
};

}  // namespace raf::referee
