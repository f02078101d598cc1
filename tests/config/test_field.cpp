// config/field.json and config/parts.json checked against the rules' tables
// (shared/docs/raf-4.0-field.md).
#include <gtest/gtest.h>

#include <set>

#include "raf/field.hpp"

using namespace raf;

namespace {

const Field& field() {
  static const Field f = [] {
    auto r = load_field(std::string(RAF_SOURCE_DIR) + "/config/field.json");
    if (!r) throw std::runtime_error(r.error().message);
    return r.value();
  }();
  return f;
}

void expect_vec_near(const Vec3& got, const Vec3& want, double tol = 1e-9) {
  EXPECT_NEAR((got - want).norm(), 0.0, tol)
      << "got " << got.transpose() << " want " << want.transpose();
}

}  // namespace

TEST(Field, HasEveryMarkerOfTheRules) {
  const auto& f = field();
  std::set<int> floor, wall;
  for (const auto& m : f.markers) (m.kind == MarkerKind::Floor ? floor : wall).insert(m.id);
  std::set<int> want_floor;
  for (int i = 0; i <= 26; ++i) want_floor.insert(i);
  for (int i = 30; i <= 35; ++i) want_floor.insert(i);
  std::set<int> want_wall;
  for (int i = 50; i <= 65; ++i) want_wall.insert(i);
  EXPECT_EQ(floor, want_floor);
  EXPECT_EQ(wall, want_wall);
  EXPECT_EQ(f.dictionary, "DICT_5X5_100");
}

TEST(Field, Marker13IsAtTheOriginFlatWithTopEdgeTowardsPlusY) {
  const FieldMarker* m = field().marker(13);
  ASSERT_NE(m, nullptr);
  expect_vec_near(m->center_mm, Vec3(0, 0, 0));
  EXPECT_DOUBLE_EQ(m->size_mm, 60);
  auto c = m->corners_mm();
  expect_vec_near(c[0], Vec3(-30, 30, 0));   // top-left
  expect_vec_near(c[1], Vec3(30, 30, 0));    // top-right
  expect_vec_near(c[2], Vec3(30, -30, 0));   // bottom-right
  expect_vec_near(c[3], Vec3(-30, -30, 0));  // bottom-left
}

TEST(Field, FloorMarkersMatchTheRulesTable) {
  struct Row {
    int id;
    double x, y;
  };
  const Row rows[] = {{0, -695, 355},   {4, 0, 355},     {30, 227, 355},   {31, 468, 355},
                      {5, 695, 355},    {34, -695, 150}, {9, 695, 150},    {11, -468, 0},
                      {16, 695, 0},     {35, 695, -150}, {19, -227, -150}, {21, -695, -355},
                      {32, -468, -355}, {23, 245, -355}, {26, 695, -355}};
  for (const auto& r : rows) {
    const FieldMarker* m = field().marker(r.id);
    ASSERT_NE(m, nullptr) << r.id;
    expect_vec_near(m->center_mm, Vec3(r.x, r.y, 0));
    EXPECT_DOUBLE_EQ(m->size_mm, 60) << r.id;
    expect_vec_near(m->normal(), Vec3::UnitZ());
  }
}

TEST(Field, WallMarker54FacesMinusXWithTopEdgeUp) {
  const FieldMarker* m = field().marker(54);
  ASSERT_NE(m, nullptr);
  const Mat3 r = m->rotation();
  expect_vec_near(r.col(2), -Vec3::UnitX());  // normal
  expect_vec_near(r.col(0), -Vec3::UnitY());  // right edge direction
  expect_vec_near(r.col(1), Vec3::UnitZ());   // top edge direction
  auto c = m->corners_mm();
  // Top corners are above the centre, bottom ones below; all on the plane x = 338.
  EXPECT_NEAR(c[0].z(), 120, 1e-9);
  EXPECT_NEAR(c[3].z(), 80, 1e-9);
  for (const auto& p : c) EXPECT_NEAR(p.x(), 338, 1e-9);
  // Seen from -x (facing it), top-left is at +y.
  EXPECT_NEAR(c[0].y(), 170, 1e-9);
}

TEST(Field, WallMarkersFaceIntoTheFieldAsTheRulesSay) {
  for (int id = 50; id <= 53; ++id) expect_vec_near(field().marker(id)->normal(), -Vec3::UnitY());
  for (int id = 62; id <= 65; ++id) expect_vec_near(field().marker(id)->normal(), Vec3::UnitY());
  for (int id = 54; id <= 61; ++id) {
    Vec3 want = (id % 2 == 0) ? Vec3(-Vec3::UnitX()) : Vec3(Vec3::UnitX());
    expect_vec_near(field().marker(id)->normal(), want);
    // Every wall marker stands upright: its top edge points up.
    expect_vec_near(field().marker(id)->rotation().col(1), Vec3::UnitZ());
  }
  for (int id : {50, 53, 62, 65}) {
    expect_vec_near(field().marker(id)->rotation().col(1), Vec3::UnitZ());
    EXPECT_DOUBLE_EQ(field().marker(id)->size_mm, 40);
    EXPECT_DOUBLE_EQ(field().marker(id)->center_mm.z(), 100);
  }
}

TEST(Field, ThePapersPartsLieInTheZonesTheRulesGiveThem) {
  const auto& f = field();
  auto zone_name = [&](double x, double y) {
    const Zone* z = f.zone_at(Vec2(x, y));
    return z ? z->name : std::string("none");
  };
  EXPECT_EQ(zone_name(-388, -150), "A2_in");
  EXPECT_EQ(zone_name(307, 150), "B1_in");
  EXPECT_EQ(zone_name(245, -535), "out1");
  EXPECT_EQ(zone_name(695, -535), "out4");
  EXPECT_EQ(zone_name(-695, 535), "in1");
  EXPECT_EQ(zone_name(-302.5, 0), "A1_out");
  EXPECT_EQ(zone_name(393, 0), "B2_out");
  EXPECT_EQ(zone_name(0, 0), "none");
}

TEST(Field, ZonesDoNotOverlap) {
  const auto& zs = field().zones;
  EXPECT_EQ(zs.size(), 16u);
  for (std::size_t i = 0; i < zs.size(); ++i)
    for (std::size_t j = i + 1; j < zs.size(); ++j) {
      bool apart = zs[i].max_mm.x() <= zs[j].min_mm.x() || zs[j].max_mm.x() <= zs[i].min_mm.x() ||
                   zs[i].max_mm.y() <= zs[j].min_mm.y() || zs[j].max_mm.y() <= zs[i].min_mm.y();
      EXPECT_TRUE(apart) << zs[i].name << " overlaps " << zs[j].name;
    }
}

TEST(Field, MachineSlotOrderFollowsTheRobotProtocol) {
  const auto& order = field().machine_slot_order;
  ASSERT_EQ(order.at("A").size(), 4u);
  EXPECT_EQ(order.at("A")[0], "A1_in");   // upper machine input
  EXPECT_EQ(order.at("A")[3], "A2_out");  // lower machine output
  EXPECT_EQ(order.at("B")[0], "B1_in");
  EXPECT_GT(field().zone("B1_in")->center().y(), field().zone("B2_in")->center().y());
}

TEST(Parts, IdsSizesAndHeightsAreTheRules) {
  auto p = load_parts(std::string(RAF_SOURCE_DIR) + "/config/parts.json");
  ASSERT_TRUE(p) << p.error().message;
  ASSERT_EQ(p->parts.size(), 8u);
  for (int id = 40; id <= 47; ++id) {
    ASSERT_NE(p->part(id), nullptr) << id;
    EXPECT_DOUBLE_EQ(p->part(id)->height_mm, 65);
  }
  EXPECT_DOUBLE_EQ(p->marker_size_mm, 40);
  EXPECT_EQ(p->part(39), nullptr);
}
