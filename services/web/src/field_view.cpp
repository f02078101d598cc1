#include "raf/web/field_view.hpp"

namespace raf::web {

namespace {

using Json = nlohmann::json;

Json xy(const Vec2& v) {
  return Json::array({v.x(), v.y()});
}

Json xyz(const Vec3& v) {
  return Json::array({v.x(), v.y(), v.z()});
}

// A wall marker seen from above collapses to a segment on the wall's face;
// a floor marker stays a square. Both are drawn as the polygon of the corners.
Json marker_json(const FieldMarker& m) {
  Json corners = Json::array();
  for (const auto& c : m.corners_mm()) corners.push_back(Json::array({c.x(), c.y()}));
  return {{"id", m.id},
          {"kind", m.kind == MarkerKind::Floor ? "floor" : "wall"},
          {"center_mm", xyz(m.center_mm)},
          {"size_mm", m.size_mm},
          {"normal", xyz(m.normal())},
          {"corners_xy_mm", corners}};
}

Json zone_json(const Zone& z) {
  return {{"name", z.name},        {"kind", to_string(z.kind)},      {"slot", z.slot},
          {"machine", z.machine},  {"machine_type", z.machine_type}, {"min_mm", xy(z.min_mm)},
          {"max_mm", xy(z.max_mm)}};
}

}  // namespace

Json field_view(const Field& field, const PartsConfig& parts) {
  Json markers = Json::array(), walls = Json::array(), machines = Json::array(),
       zones = Json::array(), part_ids = Json::array();
  for (const auto& m : field.markers) markers.push_back(marker_json(m));
  for (const auto& w : field.walls)
    walls.push_back(
        {{"name", w.name}, {"center_mm", xyz(w.center_mm)}, {"size_mm", xyz(w.size_mm)}});
  for (const auto& m : field.machines)
    machines.push_back({{"name", m.name},
                        {"type", m.type},
                        {"y_mm", m.y_mm},
                        {"wall_x_mm", m.wall_x_mm},
                        {"row", m.row}});
  for (const auto& z : field.zones) zones.push_back(zone_json(z));
  for (const auto& p : parts.parts) part_ids.push_back(p.id);
  return {{"schema", "raf.web.field/1"},
          {"size_mm", xy(field.size_mm)},
          {"markers", markers},
          {"walls", walls},
          {"machines", machines},
          {"zones", zones},
          {"part_body_mm", xyz(parts.body_mm)},
          {"part_marker_mm", parts.marker_size_mm},
          {"part_ids", part_ids}};
}

}  // namespace raf::web
