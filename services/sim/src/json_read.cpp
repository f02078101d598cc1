#include "json_read.hpp"

namespace raf::sim {

cv::Vec3d read_vec3(const JsonReader& r) {
  if (r.size() != 3) r.fail("expected 3 numbers");
  return {r.at(0).as_number(), r.at(1).as_number(), r.at(2).as_number()};
}

std::vector<double> read_dist(const JsonReader& r) {
  if (r.size() != 5) r.fail("expected 5 numbers (k1, k2, p1, p2, k3)");
  std::vector<double> d(5);
  for (std::size_t i = 0; i < 5; ++i) d[i] = r.at(i).as_number();
  return d;
}

Intrinsics read_intrinsics(const JsonReader& r) {
  Intrinsics c;
  c.width = r.integer("width_px");
  c.height = r.integer("height_px");
  c.fx = r.number("fx");
  c.fy = r.number("fy");
  c.cx = r.number("cx");
  c.cy = r.number("cy");
  if (r.has("dist")) c.dist = read_dist(r.at("dist"));
  return c;
}

}  // namespace raf::sim
