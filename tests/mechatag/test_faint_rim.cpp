// The faint rim's whole-circumference fit (services/mechatag/src/faint_rim):
// a disc six grey levels below a clipped face under the development
// sample's noise (sigma 11 there), which no single ray can find, is found
// from a prediction several pixels off; a plain face and a plate's border
// crossing the circle are told from it by the significance and the spread,
// and an edge outside the rim shows along the whole rim.
#include <gtest/gtest.h>

#include <limits>

#include <opencv2/imgproc.hpp>

#include "dev_sample.hpp"
#include "faint_rim.hpp"

namespace {

using namespace raf::mechatag;

constexpr double kRadius = 68;  // px: the large hole at 150 mm
const cv::Point2d kCentre(300.4, 299.7);

// A face at `face` with a disc `step` grey levels darker (anti-aliased at
// 8x, blurred as a lens would), and the noise model.
cv::Mat faint_disc(double face, double step, std::uint64_t seed) {
  constexpr int kSuper = 8, kSize = 600;
  cv::Mat big(kSize * kSuper, kSize * kSuper, CV_8UC1, cv::Scalar(face));
  cv::circle(big,
             cv::Point(cvRound((kCentre.x + 0.5) * kSuper - 0.5),
                       cvRound((kCentre.y + 0.5) * kSuper - 0.5)),
             cvRound(kRadius * kSuper), cv::Scalar(face - step), cv::FILLED, cv::LINE_8);
  cv::Mat image;
  cv::resize(big, image, cv::Size(kSize, kSize), 0, 0, cv::INTER_AREA);
  cv::GaussianBlur(image, image, cv::Size(0, 0), 1.2);
  return dev::add_sensor_noise(image, seed);
}

EllipseParams predicted_at(cv::Point2d c, double radius) {
  EllipseParams e;
  e.center = c;
  e.a = e.b = radius;
  return e;
}

TEST(FaintRim, FindsADiscSixGreyLevelsUnderAClippedFace) {
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const cv::Mat image = faint_disc(255, 6, seed);
    // 5 px off and 2 % large, as a partner's seed from its anchor.
    const auto fit = detail::faint_rim_near(
        image, predicted_at(kCentre + cv::Point2d(4, -3), kRadius * 1.02), {});
    ASSERT_TRUE(fit) << seed;
    EXPECT_LT(cv::norm(fit->ellipse.center - kCentre), 0.8) << seed;
    EXPECT_NEAR(fit->ellipse.a, kRadius, 1.5) << seed;
    EXPECT_GT(fit->figures.significance, 10) << seed;
    EXPECT_GT(fit->figures.spread, 0.4) << seed;
  }
}

// The centre's standard error from the sectors' own edges: at six grey
// levels few sectors have a significant edge of their own, so the centre is
// not pinned by them (the detector refuses it: max_faint_centre_sigma_px);
// at twelve most have, and it is well under the limit.
TEST(FaintRim, TheCentresStandardErrorFallsWithTheContrast) {
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const auto faint =
        detail::faint_rim_near(faint_disc(255, 6, seed), predicted_at(kCentre, kRadius), {});
    const auto clear =
        detail::faint_rim_near(faint_disc(255, 12, seed), predicted_at(kCentre, kRadius), {});
    ASSERT_TRUE(faint && clear) << seed;
    EXPECT_LT(clear->figures.centre_sigma_px, 0.75) << seed;
    EXPECT_GT(faint->figures.centre_sigma_px, clear->figures.centre_sigma_px) << seed;
    EXPECT_GT(clear->sector_share, faint->sector_share) << seed;
  }
}

TEST(FaintRim, APlainFaceIsNotSignificant) {
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const cv::Mat image = faint_disc(255, 0, seed);
    const auto fit = detail::faint_rim_near(image, predicted_at(kCentre, kRadius), {});
    ASSERT_TRUE(fit);
    EXPECT_LT(fit->figures.significance, 10) << seed;
  }
}

// A plate's border through the search: strong, but on a few sectors only.
TEST(FaintRim, AStraightBorderHasNoSpread) {
  cv::Mat image(600, 600, CV_8UC1, cv::Scalar(240));
  image.colRange(360, 600).setTo(40);
  cv::GaussianBlur(image, image, cv::Size(0, 0), 1.2);
  image = dev::add_sensor_noise(image, 3);
  // Its optimum runs to the search's limit (nothing), or it has no spread.
  const auto fit = detail::faint_rim_near(image, predicted_at(kCentre, kRadius), {});
  if (fit) {
    EXPECT_LT(fit->figures.spread, 0.25);
  }
}

// The detector's outermost-edge check for a faint rim, along the whole rim:
// a faint disc alone has nothing outside it; the same disc inside a ring
// whose outer edge, 14 px further out (beyond the search's reach), is
// stronger, shows that edge.
TEST(FaintRim, AnEdgeOutsideTheRimShowsAlongTheWholeRim) {
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const auto alone =
        detail::faint_rim_near(faint_disc(255, 6, seed), predicted_at(kCentre, kRadius), {});
    ASSERT_TRUE(alone) << seed;
    EXPECT_LT(alone->figures.outer_edge_ratio, 0.75) << seed;

    cv::Mat ringed(600, 600, CV_8UC1, cv::Scalar(255));
    cv::circle(ringed, kCentre, cvRound(kRadius + 14), cv::Scalar(237), cv::FILLED, cv::LINE_AA);
    cv::circle(ringed, kCentre, cvRound(kRadius), cv::Scalar(231), cv::FILLED, cv::LINE_AA);
    cv::GaussianBlur(ringed, ringed, cv::Size(0, 0), 1.2);
    const auto inner = detail::faint_rim_near(dev::add_sensor_noise(ringed, seed),
                                              predicted_at(kCentre, kRadius), {});
    ASSERT_TRUE(inner) << seed;
    EXPECT_NEAR(inner->ellipse.a, kRadius, 1.5) << seed;
    EXPECT_GT(inner->figures.outer_edge_ratio, 1.5) << seed;
  }
}

TEST(FaintRim, NothingAtTheImagesBorder) {
  const cv::Mat image = faint_disc(255, 6, 1);
  EXPECT_FALSE(detail::faint_rim_near(image, predicted_at({40, 300}, kRadius), {}));
}

// Shapes no rim can have (a broken prediction), and an image of the wrong
// type: nothing, and no crash.
TEST(FaintRim, NothingForAShapeThatIsNoRim) {
  const cv::Mat image = faint_disc(255, 6, 1);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (const EllipseParams& e :
       {predicted_at(kCentre, 0), predicted_at(kCentre, -5), predicted_at(kCentre, nan),
        predicted_at(kCentre, inf), predicted_at(kCentre, 1e12), predicted_at({nan, 300}, kRadius),
        predicted_at({1e300, 300}, kRadius)})
    EXPECT_FALSE(detail::faint_rim_near(image, e, {})) << e.a << " at " << e.center;
  cv::Mat as_float;
  image.convertTo(as_float, CV_32F);
  EXPECT_FALSE(detail::faint_rim_near(as_float, predicted_at(kCentre, kRadius), {}));
  EXPECT_FALSE(detail::faint_rim_near(cv::Mat(), predicted_at(kCentre, kRadius), {}));
}

}  // namespace
