#include "raf/camera/settings.hpp"

namespace raf::camera {

Result<CameraServiceSettings> load_camera_settings(const Json& services, const std::string& where) {
  CameraServiceSettings s;
  if (!services.is_object() || !services.contains("camera") || !services["camera"].is_object())
    return make_error(where + ": camera: missing");
  const Json& cam = services["camera"];
  try {
    JsonReader r(cam, "camera");
    s.pub_bind = r.string_or("pub_bind", s.pub_bind);
    s.pipeline.camera_id = r.string_or("camera_id", s.pipeline.camera_id);
    s.pipeline.extrinsics.min_markers = r.integer_or("min_field_markers", 4);
    const double max_err = r.number_or("reprojection_error_max_px", 3.0);
    s.pipeline.extrinsics.max_marker_error_px = max_err;
    s.pipeline.extrinsics.max_rms_px = max_err;
    if (s.pipeline.extrinsics.min_markers < 1) r.fail("min_field_markers: must be >= 1");
    if (r.has("detector")) {
      auto d = r.at("detector");
      auto& ds = s.pipeline.detector;
      ds.full_search_max_width = d.integer_or("full_search_max_width", ds.full_search_max_width);
      ds.full_search_every = d.integer_or("full_search_every", ds.full_search_every);
      ds.tracking = d.boolean_or("tracking", ds.tracking);
      ds.roi_margin = d.number_or("roi_margin", ds.roi_margin);
    }
  } catch (const KeyError& e) {
    return make_error(where + ": " + e.key + ": " + e.reason);
  } catch (const Json::exception& e) {
    return make_error(where + ": camera: " + e.what());
  }
  if (cam.contains("smoothing")) {
    auto smoothing = SmoothingSettings::from_json(cam["smoothing"]);
    if (!smoothing) return make_error(where + ": " + smoothing.error().message);
    s.pipeline.smoothing = *smoothing;
  }
  return s;
}

}  // namespace raf::camera
