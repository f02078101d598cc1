#include "raf/camera/settings.hpp"

namespace raf::camera {

namespace {

void read_detector(const JsonReader& d, DetectorSettings& ds) {
  // A schedule in frames gives a different guarantee at every frame rate.
  if (d.has("full_search_every"))
    d.at("full_search_every")
        .fail("removed: the full search is scheduled in capture time (full_search_interval_ms)");
  d.only_keys({"full_search_max_width", "tracking", "full_search_interval_ms",
               "full_search_in_background", "roi_margin", "carry_unchanged",
               "search_since_searched", "full_search_smoothing", "lost_search_s",
               "change_threshold", "background_time_constant_s"});
  ds.full_search_max_width = d.integer_or("full_search_max_width", ds.full_search_max_width);
  ds.tracking = d.boolean_or("tracking", ds.tracking);
  ds.full_search_interval_ms = d.number_or("full_search_interval_ms", ds.full_search_interval_ms);
  ds.full_search_in_background =
      d.boolean_or("full_search_in_background", ds.full_search_in_background);
  ds.roi_margin = d.number_or("roi_margin", ds.roi_margin);
  ds.carry_unchanged = d.boolean_or("carry_unchanged", ds.carry_unchanged);
  ds.change.since_searched = d.boolean_or("search_since_searched", ds.change.since_searched);
  ds.full_search_smoothing = d.boolean_or("full_search_smoothing", ds.full_search_smoothing);
  ds.lost_search_s = d.number_or("lost_search_s", ds.lost_search_s);
  ds.change.threshold = d.number_or("change_threshold", ds.change.threshold);
  ds.change.background_time_constant_s =
      d.number_or("background_time_constant_s", ds.change.background_time_constant_s);
  if (ds.full_search_max_width < 0 || ds.full_search_max_width > 100'000)
    d.at("full_search_max_width").fail("must be 0..100000 (pixels; 0: no decimation)");
  if (!(ds.full_search_interval_ms > 0 && ds.full_search_interval_ms <= 60'000))
    d.at("full_search_interval_ms").fail("must be > 0 and at most 60000");
  if (!(ds.roi_margin >= 0 && ds.roi_margin <= 5)) d.at("roi_margin").fail("must be 0 to 5");
  if (!(ds.lost_search_s >= 0 && ds.lost_search_s <= 600))
    d.at("lost_search_s").fail("must be 0 to 600");
  if (!(ds.change.threshold > 0 && ds.change.threshold < 255))
    d.at("change_threshold").fail("must be above 0 and below 255");
  if (!(ds.change.background_time_constant_s > 0 && ds.change.background_time_constant_s <= 3600))
    d.at("background_time_constant_s").fail("must be above 0 and at most 3600");
}

CameraServiceSettings read_camera(const JsonReader& r) {
  CameraServiceSettings s;
  r.only_keys({"pub_bind", "camera_id", "min_field_markers", "reprojection_error_max_px",
               "detector", "smoothing", "part_corner_error_min_px", "part_corner_error_ratio"});
  s.pub_bind = r.string_or("pub_bind", s.pub_bind);
  s.pipeline.camera_id = r.string_or("camera_id", s.pipeline.camera_id);
  s.pipeline.extrinsics.min_markers = r.integer_or("min_field_markers", 4);
  const double max_err = r.number_or("reprojection_error_max_px", 3.0);
  s.pipeline.extrinsics.max_marker_error_px = max_err;
  s.pipeline.extrinsics.max_rms_px = max_err;
  if (s.pipeline.extrinsics.min_markers < 1 || s.pipeline.extrinsics.min_markers > 1000)
    r.at("min_field_markers").fail("must be 1..1000");
  if (!(max_err > 0 && max_err <= 1000))
    r.at("reprojection_error_max_px").fail("must be above 0 and at most 1000 (pixels)");
  if (s.pub_bind.empty()) r.at("pub_bind").fail("must not be empty");
  if (s.pipeline.camera_id.empty()) r.at("camera_id").fail("must not be empty");
  if (r.has("detector")) read_detector(r.at("detector"), s.pipeline.detector);
  if (r.has("smoothing")) s.pipeline.smoothing = read_smoothing(r.at("smoothing"));
  auto& gate = s.pipeline.part_corners;
  gate.min_px = r.number_or("part_corner_error_min_px", gate.min_px);
  gate.ratio = r.number_or("part_corner_error_ratio", gate.ratio);
  if (!(gate.min_px >= 0 && gate.min_px <= 100))
    r.at("part_corner_error_min_px").fail("must be 0 to 100 (pixels; 0: every part reported)");
  if (!(gate.ratio >= 0 && gate.ratio <= 100))
    r.at("part_corner_error_ratio").fail("must be 0 to 100");
  return s;
}

}  // namespace

// services.json's camera section, strictly: a misspelt key is refused with
// its path, as a value out of range is.
Result<CameraServiceSettings> load_camera_settings(const Json& services, const std::string& where) {
  auto s = parse_json<CameraServiceSettings>(services, where, [](const JsonReader& root) {
    if (!root.has("camera") || !root.at("camera").json().is_object()) root.fail("camera: missing");
    return read_camera(root.at("camera"));
  });
  if (!s) return make_error(s.error().message, ErrorCode::Config);
  return s;
}

}  // namespace raf::camera
