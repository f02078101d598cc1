// The rim geometry the detector's checks rest on: a centre's standard error
// from the sectors of its rim.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "raf/mechatag/ellipse.hpp"

namespace {

using raf::mechatag::centre_standard_error;
using raf::mechatag::EllipseParams;

EllipseParams rim() {
  EllipseParams e;
  e.center = {400, 300};
  e.a = 48, e.b = 44, e.angle_deg = 30;
  return e;
}

// Points on the rim every pixel of circumference from `from` to `to` (the
// ellipse's parameter, radians), `noise_px` off along the normal, and
// `shift_px` more on [shift_from, shift_to].
std::vector<cv::Point2d> rim_points(double from, double to, double noise_px, unsigned seed,
                                    double shift_px = 0, double shift_from = 0,
                                    double shift_to = 0) {
  const EllipseParams e = rim();
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, noise_px);
  std::vector<cv::Point2d> out;
  const int n = static_cast<int>(e.perimeter() * (to - from) / (2 * CV_PI));
  for (int i = 0; i < n; ++i) {
    const double t = from + (to - from) * i / n;
    const double off = noise(rng) + (t >= shift_from && t < shift_to ? shift_px : 0.0);
    out.push_back(e.at(t) + off * e.normal_at(t));
  }
  return out;
}

// A whole rim whose points scatter by 0.3 px: each 15-degree sector's mean
// is known to about 0.3 / sqrt(12) px, and 24 of them pin the centre to a
// few hundredths.
TEST(CentreStandardError, SmallForAWholeRim) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const double sigma = centre_standard_error(rim(), rim_points(0, 2 * CV_PI, 0.3, seed));
    EXPECT_GT(sigma, 0.005) << seed;
    EXPECT_LT(sigma, 0.06) << seed;
  }
}

// The same points on a third of the rim, one arc of it 3 px inside (an edge
// inside the hole taken where the rim is faint): the sectors disagree and
// show one side only, so the centre is not pinned.
TEST(CentreStandardError, LargeForAnArcOnOneSideThatDisagrees) {
  const double whole = centre_standard_error(rim(), rim_points(0, 2 * CV_PI, 0.3, 1));
  const double third = centre_standard_error(rim(), rim_points(2.6, 4.8, 0.3, 1));
  const double disagreeing =
      centre_standard_error(rim(), rim_points(2.6, 4.8, 0.3, 1, -3.0, 2.6, 3.1));
  EXPECT_GT(third, 3 * whole);
  EXPECT_GT(disagreeing, 0.5);
  EXPECT_GT(disagreeing, 5 * third);
}

TEST(CentreStandardError, InfiniteWithFewerThanFourSectors) {
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(centre_standard_error(rim(), rim_points(0, 0.7, 0.1, 1)), inf);  // 3 sectors
  EXPECT_EQ(centre_standard_error(rim(), {}), inf);
  EXPECT_EQ(centre_standard_error(EllipseParams{}, rim_points(0, 2 * CV_PI, 0.1, 1)), inf);
}

}  // namespace
