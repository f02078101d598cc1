// The field as a ray-traceable scene: the floor plane, boxes (walls, part
// bodies, robots) and printed ArUco markers as decals on their surfaces.
// Internal to raf_sim.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <opencv2/core.hpp>
#include <vector>

#include "raf/field.hpp"
#include "scenario_impl.hpp"

namespace raf::sim {

// A printed marker: cells (including the black border) on a plane.
struct Decal {
  int marker_id = 0;
  cv::Vec3d center, u, v, n;        // u: marker +x (left to right), v: towards its top edge
  double half = 0;                  // half the side, mm
  int cells = 7;                    // cells per side, border included
  std::vector<std::uint8_t> black;  // cells x cells, row 0 at the top

  // Cell index (row * cells + col) of a point given in the decal's (a, b)
  // coordinates, or -1 outside the marker.
  int cell_at(double a, double b) const {
    if (a <= -half || a >= half || b <= -half || b >= half) return -1;
    int col = int((a + half) / (2 * half) * cells);
    int row = int((half - b) / (2 * half) * cells);
    col = std::min(col, cells - 1);
    row = std::min(row, cells - 1);
    return row * cells + col;
  }
};

enum class BoxKind : std::uint8_t { Wall, PartBody, PartFeet, Clutter };

// A box standing upright, rotated by `yaw` about +z.
struct SceneBox {
  BoxKind kind = BoxKind::Wall;
  cv::Vec3d center, half;
  double cos_yaw = 1, sin_yaw = 0;
  cv::Vec3f color;                              // BGR albedo, 0..255
  int part = -1;                                // index into Scene::parts for part bodies
  std::array<std::vector<int>, 6> face_decals;  // -x, +x, -y, +y, -z, +z
};

struct ScenePart {
  int id = 0;
  double label_half = 0;  // white square around the marker on the top face
  Decal decal;            // in the box's local frame (centre 0, u = +x, v = +y)
};

// A soft shadow on the floor: a rotated rectangle with a blurred edge.
struct FloorShadow {
  cv::Vec2d center, half;
  double cos_yaw = 1, sin_yaw = 0;
  double strength = 0, blur_mm = 1;
};

struct Sample {
  cv::Vec3f bgr;
  std::uint64_t key = 0;  // equal keys: same surface and same marker cell
};

struct Ray {
  cv::Vec3d o, d;
};

// What a ray hits first.
struct Hit {
  double t = std::numeric_limits<double>::infinity();
  int box = -1;  // -1: floor (if t finite) or nothing
  int face = 0;
  int decal = -1;  // standalone decal index when box == -2
};

// The boxes and floor markers a group of rays can possibly hit (those whose
// image bounds overlap the rays' pixels); null means all of them.
struct Cull {
  std::vector<int> boxes;         // indices into Scene::boxes()
  std::vector<int> floor_decals;  // indices into Scene::floor_decals()
  std::vector<int> shadows;       // indices into Scene::shadows()
};

class Scene {
 public:
  // The static part: floor, walls and the field's markers.
  Scene(const Field& field, const PartsConfig& parts);

  // Adds the moving things at a time: parts and clutter (and their shadows),
  // and the walls' shadows (with_shadows and a shadow strength).
  void set_dynamic(const Scenario::Impl& scenario, double t_s, bool with_shadows);
  void clear_dynamic();

  Hit intersect(const Ray& ray, bool with_dynamic, const Cull* cull = nullptr) const;
  // Without the dynamic things: no parts, robots or their shadows (the
  // walls' shadows stay).
  Sample trace(const Ray& ray, bool with_dynamic, const Cull* cull = nullptr,
               Hit* hit = nullptr) const;
  // Makes `hit` the box's if the ray meets it nearer.
  void hit_if_nearer(const Ray& ray, int box, Hit& hit) const;
  Sample shade(const Ray& ray, const Hit& hit, const Cull* cull, bool with_dynamic) const;
  // The light the moving things' shadows of the cull leave at a floor point.
  float dynamic_shadow_factor(const cv::Vec3d& p, const Cull& cull) const;
  bool has_dynamic_shadows(const Cull& cull) const;
  const std::vector<int>& floor_decals() const { return floor_decals_; }

  const std::vector<Decal>& field_decals() const { return decals_; }
  std::size_t static_box_count() const { return static_boxes_; }
  const std::vector<SceneBox>& boxes() const { return boxes_; }
  const std::vector<FloorShadow>& shadows() const { return shadows_; }
  std::size_t static_shadow_count() const { return static_shadows_; }
  const PartsConfig& parts_config() const { return parts_; }
  int part_id(int part_index) const { return scene_parts_[std::size_t(part_index)].id; }

 private:
  Sample shade_floor(const cv::Vec3d& p, const Cull* cull, bool with_dynamic) const;
  Sample shade_box(const Ray& ray, const SceneBox& box, int box_index, int face,
                   const cv::Vec3d& p) const;
  float shadow_factor(const cv::Vec3d& p, const Cull* cull, bool with_dynamic) const;
  float shadows_lit(const cv::Vec3d& p, const Cull* cull, std::size_t begin, std::size_t end) const;

  Field field_;
  PartsConfig parts_;
  std::vector<Decal> decals_;      // every field marker
  std::vector<int> floor_decals_;  // indices of those lying on the floor
  std::vector<int> loose_decals_;  // neither on the floor nor on a wall face
  std::vector<SceneBox> boxes_;    // walls first, then the dynamic boxes
  std::size_t static_boxes_ = 0;
  std::vector<ScenePart> scene_parts_;
  std::vector<FloorShadow> shadows_;  // the walls' first, then the moving things'
  std::size_t static_shadows_ = 0;
  std::vector<std::vector<std::uint8_t>> part_bits_;  // by part index in parts_
};

// A marker's cells from the dictionary (1 = black), border included.
std::vector<std::uint8_t> marker_cells(const std::string& dictionary, int id, int* cells);

}  // namespace raf::sim
