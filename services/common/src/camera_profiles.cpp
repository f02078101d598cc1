#include "raf/camera_profiles.hpp"

namespace raf {
namespace {

const char* const kSourceKinds[] = {"libcamera", "aravis", "v4l2", "gst", "video", "images", "sim"};

std::vector<double> read_dist(const JsonReader& r) {
  if (r.size() != 4 && r.size() != 5 && r.size() != 8 && r.size() != 12 && r.size() != 14)
    r.fail("expected 4, 5, 8, 12 or 14 numbers (OpenCV's k1, k2, p1, p2[, k3, ...])");
  std::vector<double> d;
  for (std::size_t i = 0; i < r.size(); ++i) d.push_back(r.at(i).as_number());
  return d;
}

std::optional<Intrinsics> read_intrinsics(const JsonReader& r) {
  const char* const keys[] = {"width_px", "height_px", "fx", "fy", "cx", "cy"};
  int present = 0;
  for (const char* key : keys) present += r.has(key);
  if (present == 0) {
    if (r.has("dist")) r.at("dist").fail("distortion without intrinsics");
    return std::nullopt;
  }
  Intrinsics k;
  k.width = r.integer("width_px");
  k.height = r.integer("height_px");
  if (k.width < 16 || k.height < 16 || k.width > 65535 || k.height > 65535)
    r.fail("width_px, height_px: 16..65535 pixels");
  k.fx = r.number("fx");
  k.fy = r.number("fy");
  k.cx = r.number("cx");
  k.cy = r.number("cy");
  if (r.has("dist")) k.dist = read_dist(r.at("dist"));
  if (auto ok = k.valid(); !ok) r.fail(ok.error().message);
  return k;
}

CameraProfile read_profile(const std::string& name, const JsonReader& r) {
  r.only_keys({"source_kind", "description", "width_px", "height_px", "fx", "fy", "cx", "cy",
               "dist", "fps"});
  CameraProfile p;
  p.name = name;
  p.source_kind = r.string("source_kind");
  if (std::find(std::begin(kSourceKinds), std::end(kSourceKinds), p.source_kind) ==
      std::end(kSourceKinds))
    r.at("source_kind").fail("unknown source kind '" + p.source_kind + "'");
  p.description = r.string_or("description", "");
  p.intrinsics = read_intrinsics(r);
  p.fps = r.number("fps");
  if (!(p.fps > 0 && p.fps <= 1000)) r.at("fps").fail("must be above 0 and at most 1000");
  return p;
}

}  // namespace

Result<std::map<std::string, CameraProfile>> parse_camera_profiles(const Json& document) {
  return parse_json<std::map<std::string, CameraProfile>>(document, "", [](const JsonReader& root) {
    root.only_keys({"schema", "profiles"});
    if (root.string("schema") != "raf.cameras/1")
      root.at("schema").fail("expected \"raf.cameras/1\"");
    const JsonReader profiles = root.at("profiles");
    if (!profiles.json().is_object()) profiles.fail("expected an object of profiles");
    std::map<std::string, CameraProfile> out;
    for (const auto& [name, value] : profiles.json().items())
      out[name] = read_profile(name, profiles.at(name));
    return out;
  });
}

Result<CameraProfile> camera_profile(const Json& document, const std::string& name) {
  auto all = parse_camera_profiles(document);
  if (!all) return all.error();
  if (auto it = all->find(name); it != all->end()) return it->second;
  std::string known;
  for (const auto& [n, p] : *all) known += (known.empty() ? "" : ", ") + n;
  return make_error("profiles: unknown camera profile '" + name + "' (known: " + known + ")",
                    ErrorCode::Config);
}

}  // namespace raf
