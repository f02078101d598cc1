// The Robot@Factory 4.0 field as data: markers, walls, machines, zones, parts.
// Loaded from config/field.json and config/parts.json; no constants here.
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "raf/result.hpp"

namespace raf {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

enum class MarkerKind { Floor, Wall };

struct FieldMarker {
  int id = 0;
  MarkerKind kind = MarkerKind::Floor;
  Vec3 center_mm = Vec3::Zero();
  double size_mm = 0;
  Vec3 rot_deg = Vec3::Zero();  // applied as Rx * Ry * Rz

  // Orientation of the marker in the field frame.
  Mat3 rotation() const;
  // Outward normal of the marker's printed face.
  Vec3 normal() const { return rotation().col(2); }
  // The four corners in OpenCV's ArUco order: top-left, top-right,
  // bottom-right, bottom-left, as seen looking at the printed face.
  std::array<Vec3, 4> corners_mm() const;
};

// R = Rx(rx) * Ry(ry) * Rz(rz), angles in degrees (the rules' convention).
Mat3 rotation_xyz_deg(const Vec3& rot_deg);

struct Box {
  std::string name;
  Vec3 center_mm = Vec3::Zero();
  Vec3 size_mm = Vec3::Zero();
};

enum class ZoneKind { Incoming, Outgoing, MachineInput, MachineOutput };
const char* to_string(ZoneKind kind);

struct Zone {
  std::string name;
  ZoneKind kind = ZoneKind::Incoming;
  int slot = 0;              // warehouse slot 1..4 (0 for machine zones)
  std::string machine;       // machine name for machine zones
  std::string machine_type;  // "A" or "B" for machine zones
  Vec2 min_mm = Vec2::Zero();
  Vec2 max_mm = Vec2::Zero();

  bool contains(const Vec2& p) const {
    return p.x() >= min_mm.x() && p.x() <= max_mm.x() && p.y() >= min_mm.y() && p.y() <= max_mm.y();
  }
  Vec2 center() const { return (min_mm + max_mm) / 2.0; }
};

struct Machine {
  std::string name;  // e.g. "A1"
  std::string type;  // "A" or "B"
  double y_mm = 0;
  double wall_x_mm = 0;
  std::string row;  // "upper" or "lower" for the robot protocol's slot order
};

struct Field {
  Vec2 size_mm = Vec2::Zero();
  std::string dictionary;  // OpenCV predefined dictionary name, e.g. DICT_5X5_100
  std::vector<FieldMarker> markers;
  std::vector<Box> walls;
  std::vector<Machine> machines;
  std::vector<Zone> zones;
  // Robot protocol MAP/MBP order: machine type -> four zone names.
  std::map<std::string, std::vector<std::string>> machine_slot_order;

  const FieldMarker* marker(int id) const;
  const Zone* zone(const std::string& name) const;
  // The first zone that contains the point, if any.
  const Zone* zone_at(const Vec2& p) const;
  std::vector<const Zone*> zones_of(ZoneKind kind) const;
};

struct PartSpec {
  int id = 0;
  double height_mm = 65;
};

struct PartsConfig {
  double marker_size_mm = 40;
  Vec3 body_mm{90, 60, 60};
  double feet_mm = 5;
  std::vector<PartSpec> parts;
  std::map<std::string, std::array<int, 3>> colors_bgr;

  const PartSpec* part(int id) const;
};

Result<Field> load_field(const std::filesystem::path& file);
Result<PartsConfig> load_parts(const std::filesystem::path& file);

}  // namespace raf
