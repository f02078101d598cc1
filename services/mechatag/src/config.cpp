#include "raf/mechatag/config.hpp"

#include <algorithm>
#include <functional>
#include <limits>
#include <map>

namespace raf::mechatag {

namespace {

// One table drives parsing, overrides and printing so that a new parameter is
// added in one place.
struct ParamField {
  std::function<void(DetectorParams&, const Json&)> set;
  std::function<Json(const DetectorParams&)> get;
  std::function<bool(const DetectorParams&)> valid;
};

template <class T>
ParamField field(T DetectorParams::*member, std::function<bool(T)> ok) {
  return {[member](DetectorParams& p, const Json& j) {
            if constexpr (std::is_same_v<T, bool>) {
              if (!j.is_boolean()) throw KeyError{"", "expected a boolean"};
            } else if constexpr (std::is_integral_v<T>) {
              if (!j.is_number_integer()) throw KeyError{"", "expected an integer"};
              // Never truncated: 2^32 + 60 is not a threshold of 60.
              auto v =
                  json_integer_in(j, std::numeric_limits<T>::min(), std::numeric_limits<T>::max());
              if (!v) throw KeyError{"", "out of range"};
              p.*member = static_cast<T>(*v);
              return;
            } else {
              if (!j.is_number()) throw KeyError{"", "expected a number"};
            }
            p.*member = j.get<T>();
          },
          [member](const DetectorParams& p) { return Json(p.*member); },
          [member, ok](const DetectorParams& p) { return ok(p.*member); }};
}

const std::map<std::string, ParamField>& param_fields() {
  using P = DetectorParams;
  auto pos = [](double v) { return v > 0; };
  auto nonneg = [](double v) { return v >= 0; };
  auto unit = [](double v) { return v >= 0 && v <= 1; };
  auto level = [](int v) { return v >= 0 && v <= 255; };
  static const std::map<std::string, ParamField> fields = {
      {"threshold_start", field<int>(&P::threshold_start, level)},
      {"threshold_step", field<int>(&P::threshold_step, [](int v) { return v >= 1 && v <= 255; })},
      {"threshold_max", field<int>(&P::threshold_max, level)},
      {"median_ksize",
       field<int>(&P::median_ksize,
                  [](int v) { return v == 0 || (v >= 3 && v % 2 == 1 && v <= 15); })},
      {"canny_low", field<double>(&P::canny_low, nonneg)},
      {"canny_high", field<double>(&P::canny_high, nonneg)},
      // Areas within a 16384 x 16384 image (min_area_px 1e12 made every
      // detection "not found").
      {"min_area_px",
       field<double>(&P::min_area_px, [](double v) { return v >= 0 && v <= 2.7e8; })},
      {"max_area_px", field<double>(&P::max_area_px, [](double v) { return v > 0 && v <= 2.7e8; })},
      {"min_circularity", field<double>(&P::min_circularity, unit)},
      {"min_convexity", field<double>(&P::min_convexity, unit)},
      {"max_shape_factor_error", field<double>(&P::max_shape_factor_error, pos)},
      {"roi_margin", field<double>(&P::roi_margin, [](double v) { return v >= 1; })},
      {"max_iterations", field<int>(&P::max_iterations, [](int v) { return v >= 1 && v <= 100; })},
      {"coarse_levels", field<int>(&P::coarse_levels, [](int v) { return v >= 0 && v <= 4; })},
      {"area_ratio_tolerance", field<double>(&P::area_ratio_tolerance, pos)},
      {"spacing_tolerance", field<double>(&P::spacing_tolerance, pos)},
      {"local_contrast", field<bool>(&P::local_contrast, [](bool) { return true; })},
      {"clahe_clip", field<double>(&P::clahe_clip, pos)},
      {"clahe_tiles", field<int>(&P::clahe_tiles, [](int v) { return v >= 1 && v <= 64; })},
      {"edge_sigma", field<double>(&P::edge_sigma, [](double v) { return v >= 0 && v <= 5; })},
      {"edge_band_px",
       field<double>(&P::edge_band_px, [](double v) { return v >= 0.5 && v <= 20; })},
      {"min_edge_gradient", field<double>(&P::min_edge_gradient, nonneg)},
      {"refine_passes", field<int>(&P::refine_passes, [](int v) { return v >= 0 && v <= 10; })},
      {"robust_k", field<double>(&P::robust_k, pos)},
      {"pose", field<bool>(&P::pose, [](bool) { return true; })},
      {"wall_trigger_ratio", field<double>(&P::wall_trigger_ratio, pos)},
      {"wall_min_band_px",
       field<double>(&P::wall_min_band_px, [](double v) { return v >= 0 && v <= 50; })},
      {"wall_passes", field<int>(&P::wall_passes, [](int v) { return v >= 0 && v <= 10; })},
      {"wall_rms_gate_px", field<double>(&P::wall_rms_gate_px, pos)},
      {"wall_restart_deg",
       field<double>(&P::wall_restart_deg, [](double v) { return v >= 0 && v <= 30; })},
      {"circle_seeds", field<bool>(&P::circle_seeds, [](bool) { return true; })},
      {"contour_rims", field<bool>(&P::contour_rims, [](bool) { return true; })},
      {"hough_canny", field<double>(&P::hough_canny, pos)},
      {"hough_votes", field<double>(&P::hough_votes, pos)},
      {"partner_seeds", field<bool>(&P::partner_seeds, [](bool) { return true; })},
      {"anchor_partners", field<bool>(&P::anchor_partners, [](bool) { return true; })},
      {"faint_partners", field<bool>(&P::faint_partners, [](bool) { return true; })},
      {"min_faint_anchor_coverage", field<double>(&P::min_faint_anchor_coverage, unit)},
      {"min_faint_significance", field<double>(&P::min_faint_significance, pos)},
      {"min_faint_spread", field<double>(&P::min_faint_spread, unit)},
      {"max_faint_centre_sigma_px", field<double>(&P::max_faint_centre_sigma_px, pos)},
      {"max_seed_pairs", field<int>(&P::max_seed_pairs, [](int v) { return v >= 0 && v <= 32; })},
      {"min_distance_mm", field<double>(&P::min_distance_mm, pos)},
      {"max_distance_mm", field<double>(&P::max_distance_mm, pos)},
      {"max_tilt_deg", field<double>(&P::max_tilt_deg, [](double v) { return v > 0 && v < 80; })},
      {"rim_radial_sigma_px",
       field<double>(&P::rim_radial_sigma_px, [](double v) { return v >= 0.3 && v <= 5; })},
      {"rim_tangential_sigma_px",
       field<double>(&P::rim_tangential_sigma_px, [](double v) { return v >= 0.3 && v <= 20; })},
      {"rim_noise_k", field<double>(&P::rim_noise_k, pos)},
      {"rim_low_contrast_factor",
       field<double>(&P::rim_low_contrast_factor, [](double v) { return v >= 1 && v <= 10; })},
      {"rim_face_knee", field<bool>(&P::rim_face_knee, [](bool) { return true; })},
      {"rim_knee_min_snr", field<double>(&P::rim_knee_min_snr, nonneg)},
      {"rim_faint_smoothing", field<bool>(&P::rim_faint_smoothing, [](bool) { return true; })},
      {"rim_shape_from_pose", field<bool>(&P::rim_shape_from_pose, [](bool) { return true; })},
      {"rim_shape_robust_k", field<double>(&P::rim_shape_robust_k, pos)},
      {"pose_rim_bias", field<bool>(&P::pose_rim_bias, [](bool) { return true; })},
      {"max_pose_rim_bias_px", field<double>(&P::max_pose_rim_bias_px, nonneg)},
      {"rays_first", field<bool>(&P::rays_first, [](bool) { return true; })},
      {"min_rim_coverage", field<double>(&P::min_rim_coverage, unit)},
      {"max_rim_rms_px", field<double>(&P::max_rim_rms_px, pos)},
      {"max_pose_rms_px", field<double>(&P::max_pose_rms_px, pos)},
      {"max_size_error", field<double>(&P::max_size_error, pos)},
      {"max_roundness", field<double>(&P::max_roundness, pos)},
      {"max_centre_disagreement_px", field<double>(&P::max_centre_disagreement_px, pos)},
      {"max_centre_sigma_px", field<double>(&P::max_centre_sigma_px, pos)},
      {"max_outer_edge_ratio", field<double>(&P::max_outer_edge_ratio, pos)},
      {"min_confidence", field<double>(&P::min_confidence, unit)},
  };
  return fields;
}

Result<DetectorParams> apply_fields(DetectorParams p, const Json& changes,
                                    const std::string& where) {
  if (!changes.is_object()) return make_error(where + ": expected an object");
  const auto& fields = param_fields();
  for (const auto& [key, value] : changes.items()) {
    const auto it = fields.find(key);
    if (it == fields.end()) return make_error(where + "." + key + ": unknown parameter");
    try {
      it->second.set(p, value);
    } catch (const KeyError& e) {
      return make_error(where + "." + key + ": " + e.reason);
    } catch (const Json::exception& e) {
      return make_error(where + "." + key + ": " + e.what());
    }
    if (!it->second.valid(p)) return make_error(where + "." + key + ": out of range");
  }
  if (p.threshold_max < p.threshold_start)
    return make_error(where + ".threshold_max: below threshold_start");
  if (p.max_distance_mm <= p.min_distance_mm)
    return make_error(where + ".max_distance_mm: not above min_distance_mm");
  if (p.max_area_px <= p.min_area_px)
    return make_error(where + ".max_area_px: not above min_area_px");
  return p;
}

}  // namespace

namespace {

// A key a former config had: refused by name with where its setting went.
void refuse_removed(const JsonReader& r, const char* key, const char* why) {
  if (r.has(key)) r.at(key).fail(std::string("removed: ") + why);
}

MarkerSpec parse_marker(const JsonReader& marker) {
  marker.only_keys({"holes", "spacing_mm", "depth_mm", "drill_point_deg"});
  MarkerSpec m;
  const auto holes = marker.at("holes");
  if (holes.size() != 2) holes.fail("expected two holes");
  for (std::size_t i = 0; i < 2; ++i) {
    const auto hole = holes.at(i);
    hole.only_keys({"role", "diameter_mm"});
    HoleSpec h{hole.string("role"), hole.number("diameter_mm")};
    if (!(h.diameter_mm > 0)) hole.at("diameter_mm").fail("must be > 0");
    m.holes.push_back(h);
  }
  std::sort(m.holes.begin(), m.holes.end(),
            [](const HoleSpec& a, const HoleSpec& b) { return a.diameter_mm < b.diameter_mm; });
  if (m.holes[0].diameter_mm == m.holes[1].diameter_mm)
    holes.fail("the two holes must differ in diameter (their identity is the code)");
  if (m.holes[0].role == m.holes[1].role) holes.fail("the two holes need different roles");
  m.spacing_mm = marker.number("spacing_mm");
  if (m.spacing_mm <= (m.holes[0].diameter_mm + m.holes[1].diameter_mm) / 2)
    marker.at("spacing_mm").fail("the holes overlap");
  m.depth_mm = marker.number_or("depth_mm", m.depth_mm);
  if (!(m.depth_mm >= 0 && m.depth_mm <= 100)) marker.at("depth_mm").fail("expected 0..100 mm");
  m.drill_point_deg = marker.number_or("drill_point_deg", m.drill_point_deg);
  if (!(m.drill_point_deg > 0 && m.drill_point_deg <= 180))
    marker.at("drill_point_deg").fail("expected a full cone angle in (0, 180] degrees");
  return m;
}

CameraDefaults parse_camera(const JsonReader& cam) {
  refuse_removed(cam, "pixel_um", "nothing used it; the lens is focal_px (pixels)");
  cam.only_keys({"model", "width_px", "height_px", "focal_px", "working_distance_mm"});
  CameraDefaults c;
  (void)cam.string_or("model", "");  // a label for people; must be text
  c.width_px = cam.integer_or("width_px", c.width_px);
  c.height_px = cam.integer_or("height_px", c.height_px);
  if (c.width_px < 16 || c.width_px > 16384) cam.at("width_px").fail("expected 16..16384");
  if (c.height_px < 16 || c.height_px > 16384) cam.at("height_px").fail("expected 16..16384");
  c.focal_px = cam.number_or("focal_px", c.focal_px);
  if (!(c.focal_px > 0 && c.focal_px < 1e6)) cam.at("focal_px").fail("expected > 0");
  c.working_distance_mm = cam.number_or("working_distance_mm", c.working_distance_mm);
  if (!(c.working_distance_mm > 0 && c.working_distance_mm < 1e5))
    cam.at("working_distance_mm").fail("expected > 0");
  return c;
}

}  // namespace

// Strict: every key is known (a misspelt one must not be a setting that
// silently does nothing), and the errors name the key.
Result<MechaTagConfig> parse_mechatag_config(const Json& doc, const std::string& where) {
  auto parsed = parse_json<MechaTagConfig>(doc, where, [](const JsonReader& root) {
    root.only_keys({"schema", "source", "marker", "camera", "detector"});
    if (root.has("schema") && root.string("schema") != "raf.mechatag/1")
      root.at("schema").fail("expected \"raf.mechatag/1\"");
    (void)root.string_or("source", "");
    MechaTagConfig c;
    c.marker = parse_marker(root.at("marker"));
    if (root.has("camera")) c.camera = parse_camera(root.at("camera"));
    return c;
  });
  if (!parsed) return parsed;
  if (doc.contains("detector")) {
    auto p = apply_fields(DetectorParams{}, doc.at("detector"), where + ": detector");
    if (!p) return p.error();
    parsed->detector = *p;
  }
  return parsed;
}

Result<MechaTagConfig> load_mechatag_config(const std::filesystem::path& file) {
  auto doc = load_json_file(file);
  if (!doc) return doc.error();
  return parse_mechatag_config(*doc, file.string());
}

Result<DetectorParams> apply_detector_overrides(const DetectorParams& base, const Json& changes) {
  return apply_fields(base, changes, "config");
}

Json to_json(const DetectorParams& p) {
  Json j = Json::object();
  for (const auto& [key, f] : param_fields()) j[key] = f.get(p);
  return j;
}

}  // namespace raf::mechatag
