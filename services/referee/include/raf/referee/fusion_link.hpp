// What the service needs around the fusion (fusion.hpp): which cameras it
// listens to, whether it fuses, the frames waiting for their time in the
// referee's clock, and the fused tracks in referee.state. Pure.
#pragma once

#include <deque>
#include <optional>
#include <string>
#include <vector>

#include "raf/proto/detections.hpp"
#include "raf/proto/referee.hpp"
#include "raf/referee/fusion.hpp"

namespace raf::referee {

struct ServiceOptions;

// cameras_connect, or detections_connect alone when it is empty.
std::vector<std::string> camera_endpoints(const ServiceOptions& options);

// The fusion's settings when the service fuses: several cameras, or the
// referee's own tracking asked for. One camera with "auto" or "camera" is
// today's path: the camera's own smoothing, frame by frame.
std::optional<FusionSettings> fusion_settings(const ServiceOptions& options);

// A message's sightings, kept until the camera's clock has given the frame
// its time (a frame can be held while a clock step is confirmed).
class PendingFrames {
 public:
  void remember(const proto::Detections& detections, const FusionSettings& settings);
  // The frame's sightings at its time in the referee's clock, once.
  std::optional<CameraFrame> take(const DetectionsFrame& timed);

 private:
  static constexpr std::size_t kMaxPending = 64;
  std::deque<CameraFrame> pending_;
};

// Each part's track (velocity, covariance, cameras) and each camera's place
// in the fusion, added to the state's wire form.
void add_fusion(proto::RefereeState& state, const Fusion& fusion, std::int64_t now_ns);

}  // namespace raf::referee
