#include "raf/field.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <set>

#include "raf/json_file.hpp"

namespace raf {

namespace {

double deg2rad(double d) {
  return d * std::numbers::pi / 180.0;
}

Vec3 read_vec3(const JsonReader& r) {
  if (r.size() != 3) r.fail("expected 3 numbers");
  return {r.at(0).as_number(), r.at(1).as_number(), r.at(2).as_number()};
}

Vec2 read_vec2(const JsonReader& r) {
  if (r.size() != 2) r.fail("expected 2 numbers");
  return {r.at(0).as_number(), r.at(1).as_number()};
}

ZoneKind parse_zone_kind(const JsonReader& r) {
  std::string k = r.as_string();
  if (k == "incoming") return ZoneKind::Incoming;
  if (k == "outgoing") return ZoneKind::Outgoing;
  if (k == "machine_input") return ZoneKind::MachineInput;
  if (k == "machine_output") return ZoneKind::MachineOutput;
  r.fail("unknown zone kind '" + k + "'");
}

// The convention rotation_xyz_deg implements: a file that says another one
// would place every marker wrongly, so it is refused rather than ignored.
constexpr const char* kRotationOrder =
    "R = Rx(rot_deg[0]) * Ry(rot_deg[1]) * Rz(rot_deg[2]) applied to a marker flat facing +z, "
    "top edge towards +y";

FieldMarker parse_marker(const JsonReader& r) {
  r.only_keys({"id", "kind", "center_mm", "size_mm", "rot_deg"});
  FieldMarker m;
  m.id = r.integer("id");
  std::string kind = r.string("kind");
  if (kind == "floor") {
    m.kind = MarkerKind::Floor;
  } else if (kind == "wall") {
    m.kind = MarkerKind::Wall;
  } else {
    r.at("kind").fail("expected 'floor' or 'wall'");
  }
  m.center_mm = read_vec3(r.at("center_mm"));
  m.size_mm = r.number("size_mm");
  if (m.size_mm <= 0) r.at("size_mm").fail("must be positive");
  m.rot_deg = read_vec3(r.at("rot_deg"));
  return m;
}

Zone parse_zone(const JsonReader& r) {
  r.only_keys({"name", "kind", "slot", "machine", "machine_type", "min_mm", "max_mm"});
  Zone z;
  z.name = r.string("name");
  z.kind = parse_zone_kind(r.at("kind"));
  z.slot = r.integer_or("slot", 0);
  z.machine = r.string_or("machine", "");
  z.machine_type = r.string_or("machine_type", "");
  z.min_mm = read_vec2(r.at("min_mm"));
  z.max_mm = read_vec2(r.at("max_mm"));
  if (z.min_mm.x() >= z.max_mm.x() || z.min_mm.y() >= z.max_mm.y())
    r.fail("min_mm must be below max_mm");
  return z;
}

Field parse_field(const JsonReader& r) {
  r.only_keys({"schema", "source", "size_mm", "dictionary", "rotation_order", "markers", "walls",
               "machines", "zones", "machine_slot_order"});
  if (r.string("schema") != "raf.field/1") r.at("schema").fail("expected 'raf.field/1'");
  if (r.has("rotation_order") && r.string("rotation_order") != kRotationOrder)
    r.at("rotation_order")
        .fail(std::string("the markers' rotations are read as: ") + kRotationOrder);
  Field f;
  f.size_mm = read_vec2(r.at("size_mm"));
  f.dictionary = r.string("dictionary");
  std::set<int> ids;
  JsonReader markers = r.at("markers");
  for (std::size_t i = 0; i < markers.size(); ++i) {
    f.markers.push_back(parse_marker(markers.at(i)));
    if (!ids.insert(f.markers.back().id).second) markers.at(i).fail("duplicate marker id");
  }
  JsonReader walls = r.at("walls");
  for (std::size_t i = 0; i < walls.size(); ++i) {
    JsonReader w = walls.at(i);
    w.only_keys({"name", "center_mm", "size_mm"});
    f.walls.push_back({w.string("name"), read_vec3(w.at("center_mm")), read_vec3(w.at("size_mm"))});
  }
  JsonReader machines = r.at("machines");
  for (std::size_t i = 0; i < machines.size(); ++i) {
    JsonReader m = machines.at(i);
    m.only_keys({"name", "type", "y_mm", "wall_x_mm", "row"});
    f.machines.push_back({m.string("name"), m.string("type"), m.number("y_mm"),
                          m.number("wall_x_mm"), m.string("row")});
  }
  JsonReader zones = r.at("zones");
  for (std::size_t i = 0; i < zones.size(); ++i) f.zones.push_back(parse_zone(zones.at(i)));
  JsonReader order = r.at("machine_slot_order");
  for (auto it = order.json().begin(); it != order.json().end(); ++it) {
    JsonReader names = order.at(it.key());
    for (std::size_t i = 0; i < names.size(); ++i) {
      std::string name = names.at(i).as_string();
      if (!f.zone(name)) names.at(i).fail("unknown zone '" + name + "'");
      f.machine_slot_order[it.key()].push_back(name);
    }
  }
  return f;
}

PartsConfig parse_parts(const JsonReader& r) {
  r.only_keys({"schema", "source", "marker_size_mm", "default_height_mm", "body_mm", "feet_mm",
               "parts", "colors_bgr"});
  if (r.string("schema") != "raf.parts/1") r.at("schema").fail("expected 'raf.parts/1'");
  PartsConfig p;
  p.marker_size_mm = r.number("marker_size_mm");
  double default_height = r.number("default_height_mm");
  p.body_mm = read_vec3(r.at("body_mm"));
  p.feet_mm = r.number("feet_mm");
  JsonReader parts = r.at("parts");
  for (std::size_t i = 0; i < parts.size(); ++i) {
    JsonReader e = parts.at(i);
    e.only_keys({"id", "height_mm"});
    p.parts.push_back({e.integer("id"), e.number_or("height_mm", default_height)});
  }
  if (r.has("colors_bgr")) {
    JsonReader colors = r.at("colors_bgr");
    for (auto it = colors.json().begin(); it != colors.json().end(); ++it) {
      Vec3 c = read_vec3(colors.at(it.key()));
      p.colors_bgr[it.key()] = {int(c[0]), int(c[1]), int(c[2])};
    }
  }
  return p;
}

}  // namespace

Mat3 rotation_xyz_deg(const Vec3& rot_deg) {
  using Eigen::AngleAxisd;
  return (AngleAxisd(deg2rad(rot_deg.x()), Vec3::UnitX()) *
          AngleAxisd(deg2rad(rot_deg.y()), Vec3::UnitY()) *
          AngleAxisd(deg2rad(rot_deg.z()), Vec3::UnitZ()))
      .toRotationMatrix();
}

Mat3 FieldMarker::rotation() const {
  return rotation_xyz_deg(rot_deg);
}

std::array<Vec3, 4> FieldMarker::corners_mm() const {
  const double h = size_mm / 2.0;
  // Flat marker facing +z with its top edge towards +y; OpenCV order TL, TR, BR, BL.
  const std::array<Vec3, 4> local = {Vec3(-h, h, 0), Vec3(h, h, 0), Vec3(h, -h, 0),
                                     Vec3(-h, -h, 0)};
  const Mat3 r = rotation();
  std::array<Vec3, 4> out;
  for (int i = 0; i < 4; ++i) out[i] = center_mm + r * local[i];
  return out;
}

const char* to_string(ZoneKind kind) {
  switch (kind) {
    case ZoneKind::Incoming:
      return "incoming";
    case ZoneKind::Outgoing:
      return "outgoing";
    case ZoneKind::MachineInput:
      return "machine_input";
    case ZoneKind::MachineOutput:
      return "machine_output";
  }
  return "?";
}

const FieldMarker* Field::marker(int id) const {
  for (const auto& m : markers)
    if (m.id == id) return &m;
  return nullptr;
}

const Zone* Field::zone(const std::string& name) const {
  for (const auto& z : zones)
    if (z.name == name) return &z;
  return nullptr;
}

const Zone* Field::zone_at(const Vec2& p) const {
  for (const auto& z : zones)
    if (z.contains(p)) return &z;
  return nullptr;
}

std::vector<const Zone*> Field::zones_of(ZoneKind kind) const {
  std::vector<const Zone*> out;
  for (const auto& z : zones)
    if (z.kind == kind) out.push_back(&z);
  return out;
}

const PartSpec* PartsConfig::part(int id) const {
  for (const auto& p : parts)
    if (p.id == id) return &p;
  return nullptr;
}

Result<Field> load_field(const std::filesystem::path& file) {
  return parse_json_file<Field>(file, parse_field);
}

Result<PartsConfig> load_parts(const std::filesystem::path& file) {
  return parse_json_file<PartsConfig>(file, parse_parts);
}

}  // namespace raf
