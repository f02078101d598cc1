// Scenario files: parsing and validation (errors name the offending key).
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <numbers>
#include <set>
#include <sstream>

#include "json_read.hpp"
#include "raf/camera_profiles.hpp"
#include "raf/json_file.hpp"
#include "scenario_impl.hpp"

#ifndef RAF_SIM_SOURCE_CONFIG_DIR
#define RAF_SIM_SOURCE_CONFIG_DIR ""
#endif

namespace raf::sim {

namespace {

namespace fs = std::filesystem;

// What a scenario is checked against: camera profiles, the parts and the walls.
struct Context {
  Json cameras;
  PartsConfig parts;
  Field field;
};

bool has_field_config(const fs::path& dir) {
  std::error_code ec;
  return !dir.empty() && fs::exists(dir / "field.json", ec) && fs::exists(dir / "parts.json", ec);
}

fs::path default_config_dir(const fs::path& scenario_file) {
  const fs::path beside = scenario_file.parent_path().parent_path();
  if (has_field_config(beside)) return beside;
  if (const char* env = std::getenv("RAF_CONFIG_DIR"); env && has_field_config(env)) return env;
  return RAF_SIM_SOURCE_CONFIG_DIR;
}

Result<Context> load_context(const fs::path& dir) {
  Context c;
  auto cameras = load_json_file(dir / "cameras.json");
  if (!cameras) return cameras.error();
  c.cameras = *cameras;
  auto parts = load_parts(dir / "parts.json");
  if (!parts) return parts.error();
  c.parts = *parts;
  auto field = load_field(dir / "field.json");
  if (!field) return field.error();
  c.field = *field;
  return c;
}

double positive(const JsonReader& r, const std::string& key, double fallback) {
  const double v = r.number_or(key, fallback);
  if (!(v > 0)) r.at(key).fail("must be positive");
  return v;
}

double non_negative(const JsonReader& r, const std::string& key, double fallback) {
  const double v = r.number_or(key, fallback);
  if (!(v >= 0)) r.at(key).fail("must not be negative");
  return v;
}

// A number in [lo, hi] (NaN and infinities refused too).
double in_range(const JsonReader& r, const std::string& key, double fallback, double lo,
                double hi) {
  const double v = r.number_or(key, fallback);
  if (!(v >= lo && v <= hi)) {
    std::ostringstream range;
    range << "must be " << lo << ".." << hi << " (got " << v << ")";
    r.at(key).fail(range.str());
  }
  return v;
}

// A number in (0, hi].
double positive_up_to(const JsonReader& r, const std::string& key, double fallback, double hi) {
  const double v = in_range(r, key, fallback, 0, hi);
  if (!(v > 0)) r.at(key).fail("must be positive");
  return v;
}

Intrinsics parse_intrinsics(const JsonReader& cam, const Context& ctx) {
  Intrinsics c;
  if (cam.has("profile")) {
    auto p = raf::camera_profile(ctx.cameras, cam.string("profile"));
    if (!p) cam.at("profile").fail(p.error().message);
    if (!p->intrinsics)
      cam.at("profile").fail("camera profile '" + p->name + "' has no intrinsics");
    c = *p->intrinsics;
    if (cam.has("dist")) c.dist = read_dist(cam.at("dist"));
  } else {
    c = read_intrinsics(cam);
  }
  if (c.width < 16 || c.height < 16 || c.width > 8192 || c.height > 8192)
    cam.fail("image size must be 16..8192 pixels");
  if (!(c.fx > 0) || !(c.fy > 0)) cam.fail("fx and fy must be positive");
  return c;
}

void check_keyframe_time(const JsonReader& key, double t_s, double previous) {
  if (!std::isfinite(t_s) || t_s < 0) key.at("t_s").fail("must be a time >= 0");
  if (t_s <= previous) key.at("t_s").fail("keyframe times must increase");
}

void check_eye(const JsonReader& key, const cv::Vec3d& eye, const cv::Vec3d& target,
               const Context& ctx) {
  if (!(eye[2] > 0))
    key.at("eye_mm").fail("camera at or below the floor (z = " + std::to_string(eye[2]) + ")");
  for (const Box& w : ctx.field.walls) {
    bool inside = true;
    for (int i = 0; i < 3; ++i) inside &= std::abs(eye[i] - w.center_mm[i]) < w.size_mm[i] / 2;
    if (inside) key.at("eye_mm").fail("camera inside wall '" + w.name + "'");
  }
  if (cv::norm(target - eye) < 1) key.at("target_mm").fail("target equals the eye");
}

// Each keyframe of a list [{t_s, ...}], in time order, with its time.
template <class Fn>
void for_each_key(const JsonReader& path, Fn&& fn) {
  if (path.size() == 0) path.fail("needs at least one keyframe");
  double previous = -1;
  for (std::size_t i = 0; i < path.size(); ++i) {
    const double t = path.at(i).number("t_s");
    check_keyframe_time(path.at(i), t, previous);
    fn(path.at(i), t);
    previous = t;
  }
}

// A part or robot keyframe list: "path": [{t_s, x_mm, y_mm, yaw_deg, ...}], or
// the keys themselves on the object for something that does not move.
template <class Fn>
void for_each_keyframe(const JsonReader& obj, Fn&& fn) {
  if (obj.has("path"))
    for_each_key(obj.at("path"), fn);
  else
    fn(obj, 0.0);
}

Track<6> parse_camera_path(const JsonReader& root, const Context& ctx) {
  Track<6> track;
  auto add = [&](const JsonReader& key, double t_s) {
    const cv::Vec3d eye = read_vec3(key.at("eye_mm"));
    const cv::Vec3d target = read_vec3(key.at("target_mm"));
    check_eye(key, eye, target, ctx);
    track.keys.push_back({t_s,
                          {eye[0], eye[1], eye[2], target[0], target[1], target[2]},
                          key.boolean_or("step", false)});
  };
  if (root.has("camera_path"))
    for_each_key(root.at("camera_path"), add);
  else
    add(root.at("camera"), 0);
  return track;
}

std::string part_type(const JsonReader& r, const Context& ctx) {
  const std::string type = r.string("type");
  if (type != "R" && type != "G" && type != "B") r.at("type").fail("expected 'R', 'G' or 'B'");
  if (!ctx.parts.colors_bgr.count(type)) r.at("type").fail("no colour for this type in parts.json");
  return type;
}

// Whether a part's body (feet included) at (x, y, z of its top, yaw) cuts
// into a wall by more than 0.5 mm (touching is fine: slots are flush with
// walls). Separating axes of the part's rectangle and the wall's.
bool cuts_into(const std::array<double, 4>& pose, const PartSpec& spec, const PartsConfig& parts,
               const Box& wall) {
  constexpr double kSlack = 0.5;
  const double top = pose[2], bottom = pose[2] - spec.height_mm;
  const double wall_bottom = wall.center_mm.z() - wall.size_mm.z() / 2;
  const double wall_top = wall.center_mm.z() + wall.size_mm.z() / 2;
  if (bottom >= wall_top - kSlack || top <= wall_bottom + kSlack) return false;
  const double yaw = pose[3] * std::numbers::pi / 180, c = std::cos(yaw), s = std::sin(yaw);
  const double hx = parts.body_mm[0] / 2, hy = parts.body_mm[1] / 2;
  const double wx = wall.size_mm.x() / 2, wy = wall.size_mm.y() / 2;
  const double dx = pose[0] - wall.center_mm.x(), dy = pose[1] - wall.center_mm.y();
  // Axes of the wall (x, y) and of the part (c, s), (-s, c).
  const double ext_x = std::abs(c) * hx + std::abs(s) * hy;
  const double ext_y = std::abs(s) * hx + std::abs(c) * hy;
  if (std::abs(dx) >= wx + ext_x - kSlack || std::abs(dy) >= wy + ext_y - kSlack) return false;
  const double along_u = std::abs(c * dx + s * dy), along_v = std::abs(-s * dx + c * dy);
  const double wall_u = std::abs(c) * wx + std::abs(s) * wy;
  const double wall_v = std::abs(s) * wx + std::abs(c) * wy;
  return along_u < hx + wall_u - kSlack && along_v < hy + wall_v - kSlack;
}

// Refuses a part that stands in a wall at a keyframe or passes through one
// on its way to the next, unless that way is marked "carried" (a robot lifts
// it over; the simulator draws it on its straight path).
void check_clear_of_walls(const PartTrack& track, const std::vector<std::string>& keys,
                          const std::vector<bool>& carried, const PartSpec& spec,
                          const Context& ctx) {
  auto fail_at = [&](std::size_t k, const Box& w, double t, const std::string& how,
                     const std::string& hint) {
    std::ostringstream msg;
    msg << "part " << track.id << " " << how << " wall '" << w.name << "' at t = " << std::fixed
        << std::setprecision(2) << t << " s" << hint;
    throw KeyError{keys[k], msg.str()};
  };
  for (std::size_t k = 0; k < track.path.keys.size(); ++k) {
    const auto& key = track.path.keys[k];
    for (const Box& w : ctx.field.walls)
      if (cuts_into(key.v, spec, ctx.parts, w)) fail_at(k, w, key.t_s, "stands in", "");
    if (k == 0 || carried[k] || key.step) continue;
    const auto& a = track.path.keys[k - 1].v;
    const auto& b = key.v;
    // Steps of at most 2 mm and 2 degrees: thinner than any wall.
    const double travel = std::max({std::hypot(b[0] - a[0], b[1] - a[1]) / 2,
                                    std::abs(b[2] - a[2]) / 2, std::abs(b[3] - a[3]) / 2});
    const int steps = std::max(1, int(std::ceil(travel)));
    for (int i = 1; i < steps; ++i) {
      const double u = double(i) / steps;
      std::array<double, 4> p{};
      for (std::size_t j = 0; j < 4; ++j) p[j] = a[j] + u * (b[j] - a[j]);
      const double t = track.path.keys[k - 1].t_s + u * (key.t_s - track.path.keys[k - 1].t_s);
      for (const Box& w : ctx.field.walls)
        if (cuts_into(p, spec, ctx.parts, w))
          fail_at(k, w, t, "passes through",
                  " (mark this keyframe \"carried\": true if a robot lifts it over)");
    }
  }
}

std::vector<PartTrack> parse_parts(const JsonReader& root, const Context& ctx) {
  std::vector<PartTrack> out;
  if (!root.has("parts")) return out;
  JsonReader parts = root.at("parts");
  std::set<int> seen;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    JsonReader p = parts.at(i);
    PartTrack track;
    track.id = p.integer("id");
    const PartSpec* spec = ctx.parts.part(track.id);
    if (!spec)
      p.at("id").fail("unknown part id " + std::to_string(track.id) + " (not in parts.json)");
    if (!seen.insert(track.id).second) p.at("id").fail("duplicate part id");
    track.type = part_type(p, ctx);
    std::vector<std::string> keys;  // each keyframe's key, for the wall check's messages
    std::vector<bool> carried;
    for_each_keyframe(p, [&](const JsonReader& k, double t) {
      const double z = k.number_or("z_mm", spec->height_mm);
      if (z < spec->height_mm - 1e-9) k.at("z_mm").fail("part below the floor");
      track.path.keys.push_back({t,
                                 {k.number("x_mm"), k.number("y_mm"), z, k.number_or("yaw_deg", 0)},
                                 k.boolean_or("step", false)});
      // Keys on the part itself (no path) describe its start.
      if (&k.json() != &p.json() && k.has("type")) {
        const std::string& current =
            track.type_changes.empty() ? track.type : track.type_changes.back().second;
        const std::string next = part_type(k, ctx);
        if (next != current) track.type_changes.emplace_back(t, next);
      }
      keys.push_back(k.path());
      carried.push_back(k.boolean_or("carried", false));
    });
    check_clear_of_walls(track, keys, carried, *spec, ctx);
    out.push_back(std::move(track));
  }
  return out;
}

std::vector<ClutterTrack> parse_clutter(const JsonReader& root) {
  std::vector<ClutterTrack> out;
  if (!root.has("clutter")) return out;
  JsonReader clutter = root.at("clutter");
  for (std::size_t i = 0; i < clutter.size(); ++i) {
    JsonReader c = clutter.at(i);
    ClutterTrack track;
    track.name = c.string_or("name", "clutter" + std::to_string(i));
    track.size_mm = read_vec3(c.at("size_mm"));
    for (int k = 0; k < 3; ++k)
      if (!(track.size_mm[k] > 0)) c.at("size_mm").fail("sizes must be positive");
    track.color_bgr = c.has("color_bgr") ? read_vec3(c.at("color_bgr")) : cv::Vec3d(70, 70, 75);
    for_each_keyframe(c, [&](const JsonReader& k, double t) {
      track.path.keys.push_back({t,
                                 {k.number("x_mm"), k.number("y_mm"), k.number_or("yaw_deg", 0)},
                                 k.boolean_or("step", false)});
    });
    out.push_back(std::move(track));
  }
  return out;
}

// Realistic defaults for a Pi-class sensor under indoor light; "off" disables all.
Photometry realistic_photometry() {
  Photometry p;
  p.read_noise_dn = 2.0;
  p.shot_noise_gain = 0.35;
  p.defocus_sigma_px = 0.6;
  p.vignetting = 0.25;
  p.light_gradient = 0.15;
  p.light_angle_deg = 30;
  p.shadow_strength = 0.3;
  return p;
}

// "glare": [{"x_px", "y_px", "sigma_px", "gain"}], centres inside the image.
std::vector<GlareSpot> parse_glare(const JsonReader& r, const Intrinsics& in) {
  std::vector<GlareSpot> out;
  if (!r.has("glare")) return out;
  JsonReader list = r.at("glare");
  if (!list.json().is_array()) list.fail("expected an array of spots");
  if (list.size() > 64) list.fail("at most 64 spots");
  for (std::size_t i = 0; i < list.size(); ++i) {
    JsonReader g = list.at(i);
    GlareSpot spot;
    spot.x_px = in_range(g, "x_px", -1, 0, in.width - 1);
    spot.y_px = in_range(g, "y_px", -1, 0, in.height - 1);
    spot.sigma_px = in_range(g, "sigma_px", spot.sigma_px, 0.5, 500);
    spot.gain = positive_up_to(g, "gain", spot.gain, 4);
    out.push_back(spot);
  }
  return out;
}

Photometry parse_photometry(const JsonReader& root, const Intrinsics& in, double fps) {
  if (!root.has("photometry")) return realistic_photometry();
  JsonReader r = root.at("photometry");
  if (r.json().is_string()) {
    const std::string preset = r.as_string();
    if (preset == "off") return Photometry{};
    if (preset == "realistic") return realistic_photometry();
    r.fail("expected 'off', 'realistic' or an object");
  }
  const std::string preset = r.string_or("preset", "realistic");
  if (preset != "off" && preset != "realistic")
    r.at("preset").fail("expected 'off' or 'realistic'");
  Photometry d = preset == "off" ? Photometry{} : realistic_photometry();
  // The ranges keep the pipeline's work and memory bounded and its
  // arithmetic exact: the defocus kernel is 8-bit fixed point (its weights
  // about 256 / (2.5 sigma)), and a motion blur of n px filters with an
  // n x n kernel.
  Photometry p;
  p.exposure = positive_up_to(r, "exposure", d.exposure, 16);
  p.gamma = in_range(r, "gamma", d.gamma, 0.1, 10);
  p.read_noise_dn = in_range(r, "read_noise_dn", d.read_noise_dn, 0, 64);
  p.shot_noise_gain = in_range(r, "shot_noise_gain", d.shot_noise_gain, 0, 16);
  p.defocus_sigma_px = in_range(r, "defocus_sigma_px", d.defocus_sigma_px, 0, kMaxDefocusSigmaPx);
  p.motion_blur_px = in_range(r, "motion_blur_px", d.motion_blur_px, 0, 50);
  p.motion_blur_angle_deg =
      in_range(r, "motion_blur_angle_deg", d.motion_blur_angle_deg, -360, 360);
  p.vignetting = non_negative(r, "vignetting", d.vignetting);
  if (p.vignetting >= 1) r.at("vignetting").fail("must be below 1");
  p.light_gradient = non_negative(r, "light_gradient", d.light_gradient);
  if (p.light_gradient >= 1) r.at("light_gradient").fail("must be below 1");
  p.light_angle_deg = in_range(r, "light_angle_deg", d.light_angle_deg, -360, 360);
  p.shadow_strength = in_range(r, "shadow_strength", d.shadow_strength, 0, 1);
  if (r.has("shadow_offset_mm")) {
    JsonReader o = r.at("shadow_offset_mm");
    if (o.size() != 2) o.fail("expected 2 numbers");
    p.shadow_offset_mm = {o.at(0).as_number(), o.at(1).as_number()};
    for (double v : p.shadow_offset_mm)
      if (!(std::abs(v) <= 500)) o.fail("must be -500..500 each (mm per 100 mm of height)");
  }
  p.shadow_blur_mm = positive_up_to(r, "shadow_blur_mm", d.shadow_blur_mm, 200);
  p.jpeg_quality = r.integer_or("jpeg_quality", d.jpeg_quality);
  if (p.jpeg_quality < 0 || p.jpeg_quality > 100)
    r.at("jpeg_quality").fail("must be 1..100 (0: no JPEG round trip)");
  p.glare = parse_glare(r, in);
  // A shutter cannot stay open longer than a frame.
  p.exposure_time_s = in_range(r, "exposure_time_s", d.exposure_time_s, 0, 1 / fps);
  return p;
}

Scenario::Impl parse_scenario(const JsonReader& root, const Context& ctx) {
  if (root.string("schema") != "raf.sim.scenario/1")
    root.at("schema").fail("expected 'raf.sim.scenario/1'");
  Scenario::Impl s;
  s.name = root.string_or("name", "");
  s.seed = static_cast<std::uint64_t>(root.integer_or("seed", 1));
  s.fps = positive(root, "fps", 10);
  if (root.has("frames")) {
    s.frames = root.integer("frames");
    if (s.frames < 1) root.at("frames").fail("must be at least 1");
  } else {
    s.frames = std::max<std::int64_t>(1, std::llround(positive(root, "duration_s", 1) * s.fps));
  }
  s.intrinsics = parse_intrinsics(root.at("camera"), ctx);
  s.camera = parse_camera_path(root, ctx);
  s.parts = parse_parts(root, ctx);
  s.clutter = parse_clutter(root);
  s.photometry = parse_photometry(root, s.intrinsics, s.fps);
  if (root.has("image")) {
    JsonReader img = root.at("image");
    s.image_format = img.string_or("format", "png");
    if (s.image_format == "jpeg") s.image_format = "jpg";
    if (s.image_format != "png" && s.image_format != "jpg")
      img.at("format").fail("expected 'png' or 'jpg'");
    s.jpeg_quality = img.integer_or("jpeg_quality", 95);
    if (s.jpeg_quality < 1 || s.jpeg_quality > 100) img.at("jpeg_quality").fail("must be 1..100");
    s.mono = img.boolean_or("mono", false);
  }
  return s;
}

}  // namespace

CameraPose Scenario::Impl::camera_pose(double t_s) const {
  const auto v = camera.at(t_s);
  return CameraPose::look_at({v[0], v[1], v[2]}, {v[3], v[4], v[5]});
}

Result<Scenario> Scenario::load(const fs::path& file) {
  return load(file, default_config_dir(file));
}

// A scenario file, with "extends": "other.json" (beside it) resolved: the
// same run seen another way (a second camera's pose, say) is the other file
// with this one's keys merged over it (RFC 7386), so the two never drift.
static Result<Json> load_scenario_json(const fs::path& file, int depth) {
  auto doc = load_json_file(file);
  if (!doc) return doc.error();
  if (!doc->is_object() || !doc->contains("extends")) return *doc;
  const Json& base_name = (*doc)["extends"];
  if (!base_name.is_string() || base_name.get<std::string>().empty())
    return make_error(file.string() + ": extends: expected a scenario file name");
  if (depth >= 4) return make_error(file.string() + ": extends: more than 4 levels deep");
  auto base = load_scenario_json(file.parent_path() / base_name.get<std::string>(), depth + 1);
  if (!base) return make_error(file.string() + ": extends: " + base.error().message);
  Json patch = *doc;
  patch.erase("extends");
  base->merge_patch(patch);
  return *base;
}

Result<Scenario> Scenario::load(const fs::path& file, const fs::path& config_dir) {
  auto doc = load_scenario_json(file, 0);
  if (!doc) return doc.error();
  return from_json(*doc, file.string(), config_dir);
}

Result<Scenario> Scenario::from_json(const Json& j, const std::string& where) {
  return from_json(j, where, default_config_dir(fs::path(where)));
}

Result<Scenario> Scenario::from_json(const Json& j, const std::string& where,
                                     const fs::path& config_dir) {
  auto ctx = load_context(config_dir);
  if (!ctx) return ctx.error();
  return parse_json<Scenario>(j, where, [&](const JsonReader& r) {
    Scenario s;
    s.json_ = j;
    s.impl_ = std::make_shared<const Impl>(parse_scenario(r, *ctx));
    return s;
  });
}

double Scenario::fps() const {
  return impl_->fps;
}
std::int64_t Scenario::frame_count() const {
  return impl_->frames;
}
std::string Scenario::name() const {
  return impl_->name;
}
std::uint64_t Scenario::seed() const {
  return impl_->seed;
}
std::string Scenario::image_format() const {
  return impl_->image_format;
}
int Scenario::jpeg_quality() const {
  return impl_->jpeg_quality;
}
Intrinsics Scenario::intrinsics() const {
  return impl_->intrinsics;
}

std::int64_t Scenario::t_capture_ns(std::int64_t frame_index) const {
  return std::llround(double(frame_index) * 1e9 / impl_->fps);
}

std::vector<PartTruth> Scenario::Impl::part_places(std::int64_t frame) const {
  const double time = time_s(frame);
  std::vector<PartTruth> out;
  for (const PartTrack& track : parts) {
    const auto v = track.path.at(time);
    PartTruth p;
    p.id = track.id;
    p.type = track.type_at(time);
    p.x_mm = v[0];
    p.y_mm = v[1];
    p.z_mm = v[2];
    p.yaw_deg = v[3];
    out.push_back(p);
  }
  return out;
}

std::vector<PartTruth> Scenario::parts_at(std::int64_t frame_index) const {
  return impl_->part_places(frame_index);
}

}  // namespace raf::sim
