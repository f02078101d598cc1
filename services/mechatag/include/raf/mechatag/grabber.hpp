// Where the service's `detect` op gets its frame: the plate simulator, a
// folder of image files, or an Aravis (GigE Vision) camera.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "raf/json_file.hpp"
#include "raf/mechatag/config.hpp"
#include "raf/mechatag/detector.hpp"
#include "raf/result.hpp"

namespace raf::mechatag {

class FrameGrabber {
 public:
  virtual ~FrameGrabber() = default;
  virtual std::string describe() const = 0;
  // One frame (8-bit grey or BGR); called from worker threads one at a time.
  virtual Result<cv::Mat> grab() = 0;
  // From any thread: a grab under way (and every later one) returns an error
  // soon; for a prompt stop.
  virtual void cancel() {}
  // Intrinsics the source knows (the simulator's camera), if any.
  virtual std::optional<Intrinsics> intrinsics() const { return std::nullopt; }
};

// "sim" or "sim:CASE" (e.g. sim:PBNI; cycles through the paper's sweep),
// "files:DIR" (cycles through *.png / *.jpg in name order), "aravis:NAME"
// (empty NAME: the first camera). `mechatag_doc` is config/mechatag.json.
Result<std::unique_ptr<FrameGrabber>> make_grabber(const std::string& spec,
                                                   const Json& mechatag_doc);

}  // namespace raf::mechatag
