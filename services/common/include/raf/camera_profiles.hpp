// config/cameras.json: the camera models a venue may use, each with its
// source kind, its nominal intrinsics (a lens and sensor's data sheet, not a
// calibration) and its frame rate. raf-camera takes one with --camera (its
// intrinsics until a calibration is given, its rate for image folders);
// the simulator's scenarios name one for their camera.
#pragma once

#include <map>
#include <optional>
#include <string>

#include "raf/intrinsics.hpp"
#include "raf/json_file.hpp"

namespace raf {

struct CameraProfile {
  std::string name;
  std::string source_kind;  // libcamera, aravis, v4l2, gst, video, images, sim
  std::string description;
  std::optional<Intrinsics> intrinsics;  // none for files and the simulator
  double fps = 30;
};

// Strict: every profile's keys are known, the intrinsics are whole (all of
// width_px, height_px, fx, fy, cx, cy, or none) and valid.
Result<std::map<std::string, CameraProfile>> parse_camera_profiles(const Json& document);
// One profile; an unknown name is an error that lists the known ones.
Result<CameraProfile> camera_profile(const Json& document, const std::string& name);

}  // namespace raf
