// raf-camera's settings from services.json's "camera" object.
#pragma once

#include <string>

#include "raf/camera/pipeline.hpp"
#include "raf/json_file.hpp"
#include "raf/result.hpp"

namespace raf::camera {

struct CameraServiceSettings {
  std::string pub_bind = "tcp://*:5551";
  PipelineSettings pipeline;
};

Result<CameraServiceSettings> load_camera_settings(const Json& services, const std::string& where);

}  // namespace raf::camera
