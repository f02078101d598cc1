// The plate renderer's ground truth against its own images: the rim ellipse
// must be where the rendered edge is, and the projected centre must differ
// from the ellipse centre under perspective.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "raf/json_file.hpp"
#include "raf/sim/plate.hpp"

namespace {

using namespace raf::sim;

PlateGeometry geometry() {
  auto cfg = raf::load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  EXPECT_TRUE(cfg.ok());
  auto g = PlateGeometry::from_config(*cfg);
  EXPECT_TRUE(g.ok());
  return *g;
}

struct EdgeStats {
  double worst = 0, mean = 0;
  int points = 0;
};

// Gradient maxima along the gradient (Devernay: a pixel whose central-difference
// gradient magnitude is a maximum along the dominant axis, refined by a
// parabola), of the rim's polarity (brighter outside), near the true rim; their
// geometric (Sampson) distances to the true ellipse.
EdgeStats edge_deviation(const PlateImage& img, const HoleTruth& hole) {
  cv::Mat f, gx, gy, mag;
  img.image.convertTo(f, CV_32F);
  cv::Sobel(f, gx, CV_32F, 1, 0, 1, 0.5);
  cv::Sobel(f, gy, CV_32F, 0, 1, 1, 0.5);
  cv::magnitude(gx, gy, mag);
  const cv::Matx33d& C = hole.rim_conic;
  auto sampson = [&](double x, double y) {
    const cv::Vec3d p(x, y, 1), g = C * p;
    return std::abs(p.dot(g)) / (2 * std::hypot(g[0], g[1]));
  };
  const double a = hole.rim.a + 3;
  const int x0 = static_cast<int>(hole.rim.center.x - a),
            x1 = static_cast<int>(hole.rim.center.x + a);
  const int y0 = static_cast<int>(hole.rim.center.y - a),
            y1 = static_cast<int>(hole.rim.center.y + a);
  EdgeStats s;
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      if (sampson(x, y) > 1.5) continue;
      const double ex = gx.at<float>(y, x), ey = gy.at<float>(y, x);
      if (ex * (x - hole.rim.center.x) + ey * (y - hole.rim.center.y) <= 0) continue;
      const bool horizontal = std::abs(ex) >= std::abs(ey);
      const int dx = horizontal ? 1 : 0, dy = horizontal ? 0 : 1;
      const double m = mag.at<float>(y, x), ma = mag.at<float>(y - dy, x - dx),
                   mb = mag.at<float>(y + dy, x + dx);
      if (!(m > ma && m >= mb) || m < 2) continue;
      const double eta = (ma - mb) / (2 * (ma - 2 * m + mb));
      const double d = sampson(x + eta * dx, y + eta * dy);
      s.worst = std::max(s.worst, d);
      s.mean += d;
      ++s.points;
    }
  if (s.points) s.mean /= s.points;
  return s;
}

TEST(Plate, RimEllipseMatchesRenderedEdge) {
  const auto g = geometry();
  const PlateCamera cam;
  for (const char* name : {"PBI", "PBNI", "STNI", "PTI"}) {
    const auto which = PlateCase::parse(name);
    ASSERT_TRUE(which.ok());
    const auto pose = PlatePose::from_angles({2, -1.5, 160}, 10, -5, 7);
    const auto img = render_plate(g, *which, cam, pose);
    ASSERT_EQ(img.truth.holes.size(), 2u);
    for (const auto& hole : img.truth.holes) {
      const auto s = edge_deviation(img, hole);
      // Every rim pixel contributes an edge point (the rim is 2 pi a px long).
      EXPECT_GT(s.points, 5.5 * hole.rim.b) << name << " " << hole.role;
      EXPECT_LT(s.worst, 0.3) << name << " " << hole.role;
      EXPECT_LT(s.mean, 0.08) << name << " " << hole.role;
    }
  }
}

// The image of a circle of radius r centred at (cx, 0, z) in the plate frame.
cv::Matx33d circle_image(const PlateCamera& cam, const PlatePose& pose, double cx, double r,
                         double z) {
  const cv::Vec3d t = pose.t_mm + pose.R * cv::Vec3d(0, 0, z);
  const cv::Matx33d H = cam.K() * cv::Matx33d(pose.R(0, 0), pose.R(0, 1), t[0], pose.R(1, 0),
                                              pose.R(1, 1), t[1], pose.R(2, 0), pose.R(2, 1), t[2]);
  const cv::Matx33d circle(1, 0, -cx, 0, 1, 0, -cx, 0, cx * cx - r * r);
  const cv::Matx33d Hinv = H.inv();
  return Hinv.t() * circle * Hinv;
}

double signed_distance(const cv::Matx33d& C, double x, double y) {
  const cv::Vec3d p(x, y, 1), g = C * p;
  return p.dot(g) / (2 * std::hypot(g[0], g[1]));  // negative inside
}

// A through hole seen at an angle: what shows through it is bounded by its
// top rim and by its bottom rim (the top rim translated by the plate's
// thickness along the plate's normal); between the two the wall shows, on the
// side away from the camera; outside the top rim, the face.
TEST(Plate, ThroughHoleShowsWallBetweenTopAndBottomRims) {
  const auto g = geometry();
  const PlateCamera cam;
  const auto pose = PlatePose::from_angles({2, -1.5, 150}, 12, 0, 0);
  const auto img = render_plate(g, *PlateCase::parse("PTNI"), cam, pose);
  for (std::size_t h = 0; h < g.holes.size(); ++h) {
    const double cx = g.holes[h].center_mm[0], r = g.holes[h].diameter_mm / 2;
    const auto top = circle_image(cam, pose, cx, r, 0);
    const auto bottom = circle_image(cam, pose, cx, r, g.depth_mm);
    const auto& rim = img.truth.holes[h].rim;
    int opening = 0, wall = 0, face = 0;
    for (int y = static_cast<int>(rim.center.y - rim.a - 4); y <= rim.center.y + rim.a + 4; ++y)
      for (int x = static_cast<int>(rim.center.x - rim.a - 4); x <= rim.center.x + rim.a + 4; ++x) {
        const double dt = signed_distance(top, x, y), db = signed_distance(bottom, x, y);
        const int v = img.image.at<uchar>(y, x);
        if (dt < -1.5 && db < -1.5) {
          EXPECT_LT(v, 20) << "opening at " << x << "," << y;
          ++opening;
        } else if (dt < -1.5 && db > 1.5) {
          EXPECT_GT(v, 60) << "wall at " << x << "," << y;
          EXPECT_LT(v, 170) << "wall at " << x << "," << y;
          ++wall;
        } else if (dt > 1.5 && dt < 4) {
          EXPECT_GT(v, 170) << "face at " << x << "," << y;
          ++face;
        }
      }
    // A 12 degree tilt at 150 mm: a band of several pixels (the wall's
    // image is ~ depth x sin(tilt) x f / z wide on the far side).
    EXPECT_GT(wall, 200) << h;
    EXPECT_GT(opening, 5000) << h;
    EXPECT_GT(face, 500) << h;
    // The ground-truth centre is the image of the top rim's centre.
    const cv::Vec3d c = cam.K() * (pose.R * cv::Vec3d(cx, 0, 0) + pose.t_mm);
    EXPECT_NEAR(img.truth.holes[h].center_px.x, c[0] / c[2], 1e-9);
    EXPECT_NEAR(img.truth.holes[h].center_px.y, c[1] / c[2], 1e-9);
  }
}

TEST(Plate, ProjectedCentreDiffersFromEllipseCentreUnderTilt) {
  const auto g = geometry();
  const PlateCamera cam;
  const auto tilted = plate_truth(g, *PlateCase::parse("PTI"), cam,
                                  PlatePose::from_angles({20, 10, 150}, 20, 0, 0));
  for (const auto& h : tilted.holes) {
    const double bias = cv::norm(h.center_px - h.rim.center);
    EXPECT_GT(bias, 0.1) << h.role;
    EXPECT_LT(bias, 2.0) << h.role;
  }
  // The large hole's bias is larger: it grows with the square of the radius.
  EXPECT_GT(cv::norm(tilted.holes[1].center_px - tilted.holes[1].rim.center),
            cv::norm(tilted.holes[0].center_px - tilted.holes[0].rim.center));
}

TEST(Plate, FrontalCircleGivesCircle) {
  const auto g = geometry();
  const PlateCamera cam;
  const auto t = plate_truth(g, *PlateCase::parse("PTI"), cam, PlatePose{});
  EXPECT_NEAR(t.holes[1].rim.a, 2048.0 * 5 / 150, 1e-6);
  EXPECT_NEAR(t.holes[1].rim.b, 2048.0 * 5 / 150, 1e-6);
  EXPECT_NEAR(t.holes[1].center_px.x, cam.cx + 2048.0 * 7.5 / 150, 1e-9);
  EXPECT_NEAR(cv::norm(t.holes[1].center_px - t.holes[1].rim.center), 0, 1e-9);
}

TEST(Plate, NoiseIsReproducibleFromSeed) {
  const auto g = geometry();
  PlateCamera cam;
  cam.width = 320, cam.height = 200, cam.fx = cam.fy = 400, cam.cx = 159.5, cam.cy = 99.5;
  RenderOptions o{2, 2.0, 0.02, 42};
  const auto a = render_plate(g, *PlateCase::parse("PBNI"), cam, PlatePose{}, o);
  const auto b = render_plate(g, *PlateCase::parse("PBNI"), cam, PlatePose{}, o);
  o.seed = 43;
  const auto c = render_plate(g, *PlateCase::parse("PBNI"), cam, PlatePose{}, o);
  EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_L1), 0);
  EXPECT_GT(cv::norm(a.image, c.image, cv::NORM_L1), 0);
}

TEST(Plate, BadConfigIsRefused) {
  auto cfg = raf::load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  ASSERT_TRUE(cfg.ok());
  auto bad = *cfg;
  bad["marker"]["holes"].erase(1);
  EXPECT_FALSE(PlateGeometry::from_config(bad).ok());
  EXPECT_FALSE(PlateCase::parse("XYZ").ok());
}

}  // namespace
