// The two-circle pose solver (pose.hpp) on exact rim points of known poses:
// it must land on the pose the points were made from, from its own first
// guesses and, for the wall-aware observations, from a start degrees off.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>

#include "raf/mechatag/ellipse.hpp"
#include "raf/mechatag/pose.hpp"

namespace {

using namespace raf::mechatag;

MarkerSpec marker() {
  MarkerSpec m;
  m.holes = {HoleSpec{}, HoleSpec{}};
  m.holes[0].diameter_mm = 8;
  m.holes[1].diameter_mm = 10;
  m.spacing_mm = 15;
  m.depth_mm = 3;
  return m;
}

const cv::Matx33d K(2050, 0, 963.6, 0, 2050.9, 596.5, 0, 0, 1);

struct Pose {
  cv::Vec3d rvec, tvec;
};

// The plate facing the camera (its +z, into the part, along the camera's),
// turned about its own x and y axes. (Turned half about x it shows the same
// top rims: only the depth tells the two apart.)
Pose pose(double x_deg, double y_deg, const cv::Vec3d& t) {
  return {cv::Vec3d(x_deg, y_deg, 0) * (CV_PI / 180), t};
}

// n points of hole h's rim, depth_mm into the part, under pose p (pinhole).
std::vector<cv::Point2d> rim(const MarkerSpec& m, int h, const Pose& p, double depth_mm,
                             int n = 120) {
  cv::Matx33d R;
  cv::Rodrigues(p.rvec, R);
  const double cx = (h == 0 ? -0.5 : 0.5) * m.spacing_mm, r = m.holes[h].diameter_mm / 2;
  std::vector<cv::Point2d> out;
  for (int i = 0; i < n; ++i) {
    const double phi = 2 * CV_PI * i / n;
    const cv::Vec3d x = R * cv::Vec3d(cx + r * std::cos(phi), r * std::sin(phi), depth_mm) + p.tvec;
    const cv::Vec3d u = K * x;
    out.emplace_back(u[0] / u[2], u[1] / u[2]);
  }
  return out;
}

double rotation_error_deg(const cv::Vec3d& a, const cv::Vec3d& b) {
  cv::Matx33d Ra, Rb;
  cv::Rodrigues(a, Ra);
  cv::Rodrigues(b, Rb);
  cv::Vec3d r;
  cv::Rodrigues(Ra.t() * Rb, r);
  return cv::norm(r) * 180 / CV_PI;
}

TEST(Pose, FindsThePoseOfExactRimsFromItsOwnGuesses) {
  const MarkerSpec m = marker();
  for (const Pose& truth : {pose(0, 0, {0.4, -0.3, 160}), pose(-9, 0, {1.5, 2, 155}),
                            pose(0, 7.5, {-2, 1, 178}), pose(4, -6, {0.5, -1.5, 210})}) {
    std::array<std::vector<cv::Point2d>, 2> pts{rim(m, 0, truth, 0), rim(m, 1, truth, 0)};
    std::array<EllipseParams, 2> ellipses;
    for (int h = 0; h < 2; ++h) {
      const auto conic = fit_ellipse_direct(pts[h]);
      ASSERT_TRUE(conic);
      ellipses[h] = *ellipse_from_conic(*conic);
    }
    const auto est = estimate_marker_pose(m, K, pts, ellipses);
    ASSERT_TRUE(est);
    EXPECT_LT(est->rms_px, 1e-6);
    EXPECT_LT(rotation_error_deg(est->rvec, truth.rvec), 1e-4);
    EXPECT_LT(cv::norm(est->tvec_mm - truth.tvec), 1e-4);
  }
}

double normal_error_deg(const cv::Vec3d& a, const cv::Vec3d& b) {
  cv::Matx33d Ra, Rb;
  cv::Rodrigues(a, Ra);
  cv::Rodrigues(b, Rb);
  const cv::Vec3d na(Ra(0, 2), Ra(1, 2), Ra(2, 2)), nb(Rb(0, 2), Rb(1, 2), Rb(2, 2));
  return std::acos(std::clamp(na.dot(nb), -1.0, 1.0)) * 180 / CV_PI;
}

// An edge finder's bias on a blurred rim: every rim point 0.3 px inside its
// rim (radially, in the image). Alone, the pose takes it for a tilt: face-on
// it is 5.4 degrees off (1.3 degrees at 7.5; 0.16 degrees face-on for 0.3 px
// outside); with the offset fitted (PoseOptions::rim_bias) it lands on the
// true tilt and measures the offset.
TEST(Pose, AnOffsetOfEveryRimPointIsNotTakenForATilt) {
  constexpr double kOffset =
      -0.3;  // inside: the dev sample's through holes' rim points, -0.26 to -0.29
  const MarkerSpec m = marker();
  for (const Pose& truth : {pose(0, 0, {0.4, -0.3, 160}), pose(0, 7.5, {-2, 1, 178})}) {
    std::array<std::vector<cv::Point2d>, 2> pts;
    std::array<EllipseParams, 2> ellipses;
    for (int h = 0; h < 2; ++h) {
      pts[h] = rim(m, h, truth, 0);
      const auto exact = ellipse_from_conic(*fit_ellipse_direct(pts[h]));
      for (auto& q : pts[h]) q += kOffset * (q - exact->center) / cv::norm(q - exact->center);
      ellipses[h] = *ellipse_from_conic(*fit_ellipse_direct(pts[h]));
    }
    const auto plain = estimate_marker_pose(m, K, pts, ellipses);
    const auto biased = estimate_marker_pose(m, K, pts, ellipses, PoseOptions{true});
    ASSERT_TRUE(plain && biased);
    const double plain_deg = normal_error_deg(plain->rvec, truth.rvec);
    const double biased_deg = normal_error_deg(biased->rvec, truth.rvec);
    std::printf("normal off: %.2f deg alone, %.3f deg with the offset (%.3f px)\n", plain_deg,
                biased_deg, biased->rim_bias_px);
    EXPECT_LT(biased_deg, 0.2);
    EXPECT_NEAR(biased->rim_bias_px, kOffset, 0.01);
    EXPECT_LT(cv::norm(biased->tvec_mm - truth.tvec), 0.05);
    EXPECT_LT(biased->rms_px, 0.01);
    if (truth.rvec == cv::Vec3d(0, 0, 0)) {
      EXPECT_GT(plain_deg, 2.0);  // what the offset is for
    }
  }
}

TEST(Pose, PredictedRimPassesThroughTheProjectedCircle) {
  const MarkerSpec m = marker();
  const Pose p = pose(6, -4, {1, 1, 170});
  for (int h = 0; h < 2; ++h)
    for (double depth : {0.0, m.depth_mm}) {
      const ConicMat c = predicted_rim(m, h, K, p.rvec, p.tvec, depth);
      for (const auto& pt : rim(m, h, p, depth, 24))
        EXPECT_LT(std::abs(sampson_distance(c, pt)), 1e-9);
    }
}

// A tilted through hole: on the side where its wall shows, the edge points
// lie between the top rim and the rim depth_mm below; only the rest are on
// the top rim. The wall points bound the pose, the rim points fix it.
TEST(Pose, RefinesFromWallAwareObservationsStartedDegreesOff) {
  const MarkerSpec m = marker();
  const Pose truth = pose(-8, 5, {1, -1, 165});
  std::array<RimObservations, 2> obs;
  for (int h = 0; h < 2; ++h) {
    const auto top = rim(m, h, truth, 0), bottom = rim(m, h, truth, m.depth_mm);
    const ConicMat top_conic = predicted_rim(m, h, K, truth.rvec, truth.tvec);
    const ConicMat bottom_conic = predicted_rim(m, h, K, truth.rvec, truth.tvec, m.depth_mm);
    for (std::size_t i = 0; i < top.size(); ++i) {
      if (sampson_distance(bottom_conic, top[i]) <= 0) {  // the wall is hidden here
        obs[h].on_rim.push_back(top[i]);
        continue;
      }
      const cv::Point2d between = 0.4 * top[i] + 0.6 * bottom[i];
      if (sampson_distance(top_conic, between) <= 0 && sampson_distance(bottom_conic, between) >= 0)
        obs[h].within_wall.push_back(between);
    }
    ASSERT_GE(obs[h].on_rim.size(), 24u);
    ASSERT_GE(obs[h].within_wall.size(), 12u);
  }
  const Pose off = pose(-6, 7, {1.5, -0.5, 168});
  const auto est = refine_marker_pose(m, K, obs, MarkerPoseEstimate{off.rvec, off.tvec, 0});
  ASSERT_TRUE(est);
  EXPECT_LT(est->rms_px, 1e-5);
  EXPECT_LT(rotation_error_deg(est->rvec, truth.rvec), 1e-3);
  EXPECT_LT(cv::norm(est->tvec_mm - truth.tvec), 1e-3);
}

// The opening of a through hole, every point on the nearer of the two rims:
// the pose that makes both bound it exactly is the true one.
TEST(Pose, RefinesFromTheOpeningOfAThroughHole) {
  const MarkerSpec m = marker();
  const Pose truth = pose(3, -9, {-1, 0.5, 158});
  std::array<RimObservations, 2> obs;
  for (int h = 0; h < 2; ++h) {
    const ConicMat top_conic = predicted_rim(m, h, K, truth.rvec, truth.tvec);
    const ConicMat bottom_conic = predicted_rim(m, h, K, truth.rvec, truth.tvec, m.depth_mm);
    for (const auto& pt : rim(m, h, truth, 0))
      if (sampson_distance(bottom_conic, pt) <= 0) obs[h].on_opening.push_back(pt);
    for (const auto& pt : rim(m, h, truth, m.depth_mm))
      if (sampson_distance(top_conic, pt) <= 0) obs[h].on_opening.push_back(pt);
    ASSERT_GE(obs[h].on_opening.size(), 60u);
  }
  const Pose off = pose(5, -7, {-0.5, 1, 161});
  const auto est = refine_marker_pose(m, K, obs, MarkerPoseEstimate{off.rvec, off.tvec, 0});
  ASSERT_TRUE(est);
  EXPECT_LT(est->rms_px, 1e-5);
  EXPECT_LT(rotation_error_deg(est->rvec, truth.rvec), 1e-3);
  EXPECT_LT(cv::norm(est->tvec_mm - truth.tvec), 1e-3);
}

}  // namespace
