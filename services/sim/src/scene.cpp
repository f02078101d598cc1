#include "scene.hpp"

#include <cmath>
#include <map>
#include <numbers>
#include <opencv2/aruco.hpp>

namespace raf::sim {

namespace {

// The look of the field (albedo, 0..255 BGR): printed on white, a dark table
// around it, a dim room behind.
const cv::Vec3f kFloor(222, 222, 220);
const cv::Vec3f kTable(78, 84, 90);
const cv::Vec3f kBackdrop(48, 46, 44);
const cv::Vec3f kWall(208, 210, 212);
const cv::Vec3f kInk(22, 22, 24);
const cv::Vec3f kFeet(45, 45, 45);
constexpr double kAmbient = 0.55, kDiffuse = 0.45;
const cv::Vec3d kLightDir = cv::normalize(cv::Vec3d(0.35, -0.25, 1.0));

constexpr std::uint64_t kSurfFloor = 1, kSurfTable = 2, kSurfBackdrop = 3, kSurfBox0 = 16;

std::uint64_t make_key(std::uint64_t surface, std::uint64_t region, int cell) {
  return (surface << 32) | (region << 16) | std::uint64_t(cell + 2);
}

cv::Vec3d to_cv(const Vec3& v) {
  return {v.x(), v.y(), v.z()};
}

// Brightness of a surface with normal n relative to the floor's.
float face_shade(const cv::Vec3d& n) {
  const double floor = kAmbient + kDiffuse * kLightDir[2];
  return float((kAmbient + kDiffuse * std::max(0.0, n.dot(kLightDir))) / floor);
}

cv::aruco::PREDEFINED_DICTIONARY_NAME dictionary_enum(const std::string& name) {
  using namespace cv::aruco;
  static const std::map<std::string, PREDEFINED_DICTIONARY_NAME> names = {
      {"DICT_4X4_50", DICT_4X4_50},
      {"DICT_4X4_100", DICT_4X4_100},
      {"DICT_4X4_250", DICT_4X4_250},
      {"DICT_4X4_1000", DICT_4X4_1000},
      {"DICT_5X5_50", DICT_5X5_50},
      {"DICT_5X5_100", DICT_5X5_100},
      {"DICT_5X5_250", DICT_5X5_250},
      {"DICT_5X5_1000", DICT_5X5_1000},
      {"DICT_6X6_50", DICT_6X6_50},
      {"DICT_6X6_100", DICT_6X6_100},
      {"DICT_6X6_250", DICT_6X6_250},
      {"DICT_6X6_1000", DICT_6X6_1000},
      {"DICT_7X7_50", DICT_7X7_50},
      {"DICT_7X7_100", DICT_7X7_100},
      {"DICT_7X7_250", DICT_7X7_250},
      {"DICT_7X7_1000", DICT_7X7_1000},
      {"DICT_ARUCO_ORIGINAL", DICT_ARUCO_ORIGINAL}};
  auto it = names.find(name);
  return it == names.end() ? DICT_5X5_100 : it->second;
}

bool hit_box(const SceneBox& b, const Ray& r, double& t_out, int& face_out) {
  const cv::Vec3d o = r.o - b.center;
  const double lo[3] = {b.cos_yaw * o[0] + b.sin_yaw * o[1], -b.sin_yaw * o[0] + b.cos_yaw * o[1],
                        o[2]};
  const double ld[3] = {b.cos_yaw * r.d[0] + b.sin_yaw * r.d[1],
                        -b.sin_yaw * r.d[0] + b.cos_yaw * r.d[1], r.d[2]};
  double t_near = -std::numeric_limits<double>::infinity();
  double t_far = std::numeric_limits<double>::infinity();
  int face = -1;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(ld[i]) < 1e-15) {
      if (std::abs(lo[i]) > b.half[i]) return false;
      continue;
    }
    const double inv = 1.0 / ld[i];
    double t1 = (-b.half[i] - lo[i]) * inv;
    double t2 = (b.half[i] - lo[i]) * inv;
    if (t1 > t2) std::swap(t1, t2);
    if (t1 > t_near) {
      t_near = t1;
      face = ld[i] > 0 ? 2 * i : 2 * i + 1;  // entering through the -face when moving +
    }
    t_far = std::min(t_far, t2);
    if (t_near > t_far) return false;
  }
  if (t_near <= 1e-9 || face < 0) return false;
  t_out = t_near;
  face_out = face;
  return true;
}

cv::Vec3d local_point(const SceneBox& b, const cv::Vec3d& p) {
  const cv::Vec3d o = p - b.center;
  return {b.cos_yaw * o[0] + b.sin_yaw * o[1], -b.sin_yaw * o[0] + b.cos_yaw * o[1], o[2]};
}

cv::Vec3d face_normal(const SceneBox& b, int face) {
  const double s = (face % 2) ? 1.0 : -1.0;
  switch (face / 2) {
    case 0:
      return {s * b.cos_yaw, s * b.sin_yaw, 0};
    case 1:
      return {-s * b.sin_yaw, s * b.cos_yaw, 0};
    default:
      return {0, 0, s};
  }
}

Decal make_decal(const FieldMarker& m, const std::string& dictionary) {
  Decal d;
  d.marker_id = m.id;
  const Mat3 r = m.rotation();
  d.center = to_cv(m.center_mm);
  d.u = to_cv(r.col(0));
  d.v = to_cv(r.col(1));
  d.n = to_cv(r.col(2));
  d.half = m.size_mm / 2;
  d.black = marker_cells(dictionary, m.id, &d.cells);
  return d;
}

}  // namespace

std::vector<std::uint8_t> marker_cells(const std::string& dictionary, int id, int* cells) {
  auto dict = cv::aruco::getPredefinedDictionary(dictionary_enum(dictionary));
  const int n = dict->markerSize + 2;
  cv::Mat img;
  dict->drawMarker(id, n, img, 1);
  std::vector<std::uint8_t> out(std::size_t(n) * n);
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c) out[std::size_t(r) * n + c] = img.at<std::uint8_t>(r, c) < 128;
  *cells = n;
  return out;
}

Scene::Scene(const Field& field, const PartsConfig& parts) : field_(field), parts_(parts) {
  for (const Box& w : field.walls) {
    SceneBox b;
    b.kind = BoxKind::Wall;
    b.center = to_cv(w.center_mm);
    b.half = to_cv(w.size_mm) * 0.5;
    b.color = kWall;
    boxes_.push_back(b);
  }
  static_boxes_ = boxes_.size();
  for (const FieldMarker& m : field.markers) {
    decals_.push_back(make_decal(m, field.dictionary));
    const Decal& d = decals_.back();
    const int index = int(decals_.size()) - 1;
    if (std::abs(d.center[2]) < 1e-6 && d.n[2] > 0.999999) {
      floor_decals_.push_back(index);
      continue;
    }
    // A wall marker belongs to the face it lies on (same plane, same normal).
    bool attached = false;
    for (SceneBox& b : boxes_) {
      for (int face = 0; face < 6 && !attached; ++face) {
        const cv::Vec3d n = face_normal(b, face);
        if (n.dot(d.n) < 0.999) continue;
        const cv::Vec3d lp = local_point(b, d.center);
        const int axis = face / 2;
        if (std::abs(std::abs(lp[axis]) - b.half[axis]) > 0.5) continue;
        bool inside = true;
        for (int k = 0; k < 3; ++k)
          if (k != axis && std::abs(lp[k]) > b.half[k] + 1e-6) inside = false;
        if (!inside) continue;
        b.face_decals[face].push_back(index);
        attached = true;
      }
      if (attached) break;
    }
    if (!attached) loose_decals_.push_back(index);
  }
  for (const PartSpec& p : parts.parts) {
    int cells = 0;
    part_bits_.push_back(marker_cells(field.dictionary, p.id, &cells));
  }
}

void Scene::clear_dynamic() {
  boxes_.resize(static_boxes_);
  scene_parts_.clear();
  shadows_.clear();
  static_shadows_ = 0;
}

void Scene::set_dynamic(const Scenario::Impl& scenario, double t_s, bool with_shadows) {
  clear_dynamic();
  const Photometry& ph = scenario.photometry;
  // A box's shadow: its footprint swept from where it stands to where its
  // top's shadow falls (shadow_offset_mm per 100 mm of height), as the
  // rectangle around both in the box's frame.
  auto add_shadow = [&](const SceneBox& b, double top_z) {
    if (!with_shadows || ph.shadow_strength <= 0) return;
    FloorShadow s;
    const double scale = top_z / 100.0;
    const double ox = ph.shadow_offset_mm[0] * scale, oy = ph.shadow_offset_mm[1] * scale;
    const double lx = b.cos_yaw * ox + b.sin_yaw * oy, ly = -b.sin_yaw * ox + b.cos_yaw * oy;
    s.center = {b.center[0] + ox / 2, b.center[1] + oy / 2};
    s.half = {b.half[0] + std::abs(lx) / 2, b.half[1] + std::abs(ly) / 2};
    s.cos_yaw = b.cos_yaw;
    s.sin_yaw = b.sin_yaw;
    s.strength = ph.shadow_strength;
    s.blur_mm = ph.shadow_blur_mm;
    shadows_.push_back(s);
  };
  // The walls' shadows first: they never move (the background keeps them).
  for (std::size_t i = 0; i < static_boxes_; ++i)
    add_shadow(boxes_[i], boxes_[i].center[2] + boxes_[i].half[2]);
  static_shadows_ = shadows_.size();
  const double marker_half = parts_.marker_size_mm / 2;
  for (const PartTrack& track : scenario.parts) {
    const auto v = track.path.at(t_s);  // x, y, z of the top, yaw
    const PartSpec* spec = parts_.part(track.id);
    const double height = spec ? spec->height_mm : v[2];
    const double yaw = v[3] * std::numbers::pi / 180.0;
    const double bottom = v[2] - height;
    const auto& c = parts_.colors_bgr.at(track.type_at(t_s));
    ScenePart sp;
    sp.id = track.id;
    // The marker's quiet zone: a white square as wide as the body's short
    // side; the rest of the top has the body's colour.
    int cells = 7;
    sp.decal.black = marker_cells(field_.dictionary, track.id, &cells);
    sp.decal.cells = cells;
    sp.decal.half = marker_half;
    sp.decal.marker_id = track.id;
    sp.label_half = std::min(parts_.body_mm[0], parts_.body_mm[1]) / 2;
    scene_parts_.push_back(sp);

    SceneBox body;
    body.kind = BoxKind::PartBody;
    body.center = {v[0], v[1], bottom + (parts_.feet_mm + height) / 2};
    body.half = {parts_.body_mm[0] / 2, parts_.body_mm[1] / 2, (height - parts_.feet_mm) / 2};
    body.cos_yaw = std::cos(yaw);
    body.sin_yaw = std::sin(yaw);
    body.color = cv::Vec3f(float(c[0]), float(c[1]), float(c[2]));
    body.part = int(scene_parts_.size()) - 1;
    boxes_.push_back(body);
    if (parts_.feet_mm > 0) {
      SceneBox feet = body;
      feet.kind = BoxKind::PartFeet;
      feet.center[2] = bottom + parts_.feet_mm / 2;
      feet.half = {std::max(1.0, body.half[0] - 8), std::max(1.0, body.half[1] - 8),
                   parts_.feet_mm / 2};
      feet.color = kFeet;
      feet.part = -1;
      boxes_.push_back(feet);
    }
    add_shadow(body, v[2]);
  }
  for (const ClutterTrack& track : scenario.clutter) {
    const auto v = track.path.at(t_s);
    const double yaw = v[2] * std::numbers::pi / 180.0;
    SceneBox b;
    b.kind = BoxKind::Clutter;
    b.center = {v[0], v[1], track.size_mm[2] / 2};
    b.half = track.size_mm * 0.5;
    b.cos_yaw = std::cos(yaw);
    b.sin_yaw = std::sin(yaw);
    b.color = cv::Vec3f(track.color_bgr);
    boxes_.push_back(b);
    add_shadow(b, track.size_mm[2]);
  }
}

Hit Scene::intersect(const Ray& ray, bool with_dynamic, const Cull* cull) const {
  Hit hit;
  if (ray.d[2] < 0 && ray.o[2] > 0) hit.t = -ray.o[2] / ray.d[2];
  auto try_box = [&](std::size_t i) {
    double t = 0;
    int face = 0;
    if (hit_box(boxes_[i], ray, t, face) && t < hit.t) {
      hit.t = t;
      hit.box = int(i);
      hit.face = face;
    }
  };
  if (cull) {
    for (int i : cull->boxes)
      if (with_dynamic || std::size_t(i) < static_boxes_) try_box(std::size_t(i));
  } else {
    const std::size_t n = with_dynamic ? boxes_.size() : static_boxes_;
    for (std::size_t i = 0; i < n; ++i) try_box(i);
  }
  for (int index : loose_decals_) {
    const Decal& d = decals_[std::size_t(index)];
    const double dn = ray.d.dot(d.n);
    if (dn >= 0) continue;  // seen from behind
    const double t = (d.center - ray.o).dot(d.n) / dn;
    if (t <= 0 || t > hit.t + 1e-9) continue;
    const cv::Vec3d q = ray.o + t * ray.d - d.center;
    if (d.cell_at(q.dot(d.u), q.dot(d.v)) < 0) continue;
    hit.t = t;
    hit.box = -2;
    hit.decal = index;
  }
  return hit;
}

// How much light reaches a floor point: each shadow keeps (1 - its cover) of
// it, multiplied in index order (the same bytes whatever else a cull holds).
float Scene::shadow_factor(const cv::Vec3d& p, const Cull* cull, bool with_dynamic) const {
  const std::size_t end = with_dynamic ? shadows_.size() : static_shadows_;
  return shadows_lit(p, cull, 0, end);
}

float Scene::dynamic_shadow_factor(const cv::Vec3d& p, const Cull& cull) const {
  return shadows_lit(p, &cull, static_shadows_, shadows_.size());
}

bool Scene::has_dynamic_shadows(const Cull& cull) const {
  for (int i : cull.shadows)
    if (std::size_t(i) >= static_shadows_ && std::size_t(i) < shadows_.size()) return true;
  return false;
}

float Scene::shadows_lit(const cv::Vec3d& p, const Cull* cull, std::size_t begin,
                         std::size_t end) const {
  double lit = 1;
  auto add = [&](const FloorShadow& s) {
    const double dx = p[0] - s.center[0], dy = p[1] - s.center[1];
    const double qx = std::abs(s.cos_yaw * dx + s.sin_yaw * dy) - s.half[0];
    const double qy = std::abs(-s.sin_yaw * dx + s.cos_yaw * dy) - s.half[1];
    // Far outside the soft edge: no cover (and no square root).
    if (qx >= s.blur_mm / 2 || qy >= s.blur_mm / 2) return;
    const double outside = std::hypot(std::max(qx, 0.0), std::max(qy, 0.0));
    const double sd = outside + std::min(std::max(qx, qy), 0.0);
    lit *= 1 - std::clamp(0.5 - sd / s.blur_mm, 0.0, 1.0) * s.strength;
  };
  if (cull) {
    for (int i : cull->shadows)
      if (std::size_t(i) >= begin && std::size_t(i) < end) add(shadows_[std::size_t(i)]);
  } else {
    for (std::size_t i = begin; i < end; ++i) add(shadows_[i]);
  }
  return float(lit);
}

void Scene::hit_if_nearer(const Ray& ray, int box, Hit& hit) const {
  double t = 0;
  int face = 0;
  if (hit_box(boxes_[std::size_t(box)], ray, t, face) && t < hit.t) {
    hit.t = t;
    hit.box = box;
    hit.face = face;
  }
}

Sample Scene::shade_floor(const cv::Vec3d& p, const Cull* cull, bool with_dynamic) const {
  const bool on_field =
      std::abs(p[0]) <= field_.size_mm.x() / 2 && std::abs(p[1]) <= field_.size_mm.y() / 2;
  const float light = shadows_.empty() ? 1.0f : shadow_factor(p, cull, with_dynamic);
  if (!on_field) return {kTable * light, make_key(kSurfTable, 0, -1)};
  auto try_decal = [&](std::size_t k, Sample& out) {
    const Decal& d = decals_[std::size_t(floor_decals_[k])];
    const double ax = p[0] - d.center[0], ay = p[1] - d.center[1];
    if (std::abs(ax) > 1.5 * d.half || std::abs(ay) > 1.5 * d.half) return false;
    const int cell = d.cell_at(ax * d.u[0] + ay * d.u[1], ax * d.v[0] + ay * d.v[1]);
    if (cell < 0) return false;
    const cv::Vec3f& c = d.black[std::size_t(cell)] ? kInk : kFloor;
    out = {c * light, make_key(kSurfFloor, k + 1, cell)};
    return true;
  };
  Sample out;
  if (cull) {
    for (int k : cull->floor_decals)
      if (try_decal(std::size_t(k), out)) return out;
  } else {
    for (std::size_t k = 0; k < floor_decals_.size(); ++k)
      if (try_decal(k, out)) return out;
  }
  return {kFloor * light, make_key(kSurfFloor, 0, -1)};
}

Sample Scene::shade_box(const Ray& ray, const SceneBox& b, int box_index, int face,
                        const cv::Vec3d& p) const {
  const float shade = face_shade(face_normal(b, face));
  const std::uint64_t surface = kSurfBox0 + std::uint64_t(box_index) * 8 + std::uint64_t(face);
  if (b.kind == BoxKind::PartBody && face == 5 && b.part >= 0) {
    const ScenePart& sp = scene_parts_[std::size_t(b.part)];
    const cv::Vec3d lp = local_point(b, p);
    if (std::abs(lp[0]) < sp.label_half && std::abs(lp[1]) < sp.label_half) {
      const auto it = parts_.colors_bgr.find("W");
      const cv::Vec3f label =
          it == parts_.colors_bgr.end()
              ? cv::Vec3f(240, 240, 240)
              : cv::Vec3f(float(it->second[0]), float(it->second[1]), float(it->second[2]));
      const int cell = sp.decal.cell_at(lp[0], lp[1]);
      if (cell < 0) return {label * shade, make_key(surface, 1, -1)};
      return {(sp.decal.black[std::size_t(cell)] ? kInk : label) * shade,
              make_key(surface, 2, cell)};
    }
  }
  const auto& on_face = b.face_decals[std::size_t(face)];
  for (std::size_t k = 0; k < on_face.size(); ++k) {
    const Decal& d = decals_[std::size_t(on_face[k])];
    // Where the ray meets the marker's own plane: the field's tables may put
    // a marker a fraction of a millimetre off its wall's face, and the ground
    // truth follows the marker.
    const double dn = ray.d.dot(d.n);
    const cv::Vec3d q = std::abs(dn) > 1e-12
                            ? ray.o + ((d.center - ray.o).dot(d.n) / dn) * ray.d - d.center
                            : p - d.center;
    const int cell = d.cell_at(q.dot(d.u), q.dot(d.v));
    if (cell < 0) continue;
    return {(d.black[std::size_t(cell)] ? kInk : b.color) * shade, make_key(surface, k + 1, cell)};
  }
  return {b.color * shade, make_key(surface, 0, -1)};
}

Sample Scene::shade(const Ray& ray, const Hit& hit, const Cull* cull, bool with_dynamic) const {
  if (!std::isfinite(hit.t)) return {kBackdrop, make_key(kSurfBackdrop, 0, -1)};
  const cv::Vec3d p = ray.o + hit.t * ray.d;
  if (hit.box == -1) return shade_floor(p, cull, with_dynamic);
  if (hit.box == -2) {
    const Decal& d = decals_[std::size_t(hit.decal)];
    const cv::Vec3d q = p - d.center;
    const int cell = d.cell_at(q.dot(d.u), q.dot(d.v));
    const cv::Vec3f c = (cell >= 0 && d.black[std::size_t(cell)]) ? kInk : kFloor;
    return {c * face_shade(d.n), make_key(1000000 + std::uint64_t(hit.decal), 0, cell)};
  }
  return shade_box(ray, boxes_[std::size_t(hit.box)], hit.box, hit.face, p);
}

Sample Scene::trace(const Ray& ray, bool with_dynamic, const Cull* cull, Hit* hit_out) const {
  const Hit hit = intersect(ray, with_dynamic, cull);
  if (hit_out) *hit_out = hit;
  return shade(ray, hit, cull, with_dynamic);
}

}  // namespace raf::sim
