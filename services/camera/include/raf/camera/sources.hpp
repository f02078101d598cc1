// Frame sources by spec: images:DIR, video:FILE, sim:SCENARIO,
// v4l2:/dev/videoN, gst:PIPELINE, aravis:NAME, libcamera:[ID][,WxH].
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "raf/camera/frame_source.hpp"
#include "raf/field.hpp"
#include "raf/result.hpp"

namespace raf::camera {

struct SourceOptions {
  double fps = 30;         // images: capture times when there is no timestamps.txt
  bool realtime = false;   // sim: pace frames at the scenario's rate (same as speed 1)
  double speed = 0;        // sim: pace at this many times the scenario's rate (0: off)
  bool loop = false;       // images, video, sim: start again at the end
  std::string config_dir;  // sim: where field.json and parts.json are
  // sim, paced: the wall-clock instant (ns since the Unix epoch) of the
  // scenario's time 0, shared by every camera of one run so that they stamp
  // the same simulated instant alike (0: the instant the source opens).
  std::int64_t epoch_ns = 0;
};

Result<std::unique_ptr<FrameSource>> make_source(const std::string& spec,
                                                 const SourceOptions& options);

// Aravis: a GigE Vision / USB3 Vision camera by name (empty: the first one).
std::unique_ptr<FrameSource> make_aravis_source(const std::string& name);
// libcamera: a camera by id or index (empty: the first one), optionally at
// WIDTHxHEIGHT; without libcamera at build time a source whose open() says so.
Result<std::unique_ptr<FrameSource>> make_libcamera_source(const std::string& target);
// The simulator; nullptr with an error when raf_sim is not built in.
Result<std::unique_ptr<FrameSource>> make_sim_source(const std::string& scenario,
                                                     const SourceOptions& options);

}  // namespace raf::camera
