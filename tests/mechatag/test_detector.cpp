// Detection accuracy on simulator plates (a small subset of the paper's
// sweep) against the renderer's ground truth, with committed tolerances.
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>

#include "raf/mechatag/config.hpp"
#include "raf/mechatag/detector.hpp"
#include "raf/sim/plate.hpp"

namespace {

using namespace raf;

struct Fixture {
  Json doc = *load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  mechatag::MechaTagConfig config = *mechatag::parse_mechatag_config(doc, "mechatag.json");
  sim::PlateGeometry geometry = *sim::PlateGeometry::from_config(doc);
  sim::PlateCamera camera;
};

double rotation_error_deg(const cv::Matx33d& a, const cv::Matx33d& b) {
  cv::Vec3d r;
  cv::Rodrigues(a.t() * b, r);
  return cv::norm(r) * 180 / CV_PI;
}

struct Case {
  const char* name;
  cv::Vec3d angles;
  double distance_mm;
};

TEST(Detector, NoiselessSubsetMatchesGroundTruth) {
  Fixture f;
  const mechatag::Detector detector(f.config);
  mechatag::CameraIntrinsics k;
  k.K = f.camera.K();
  for (const Case& c :
       {Case{"PBI", {0, 0, 0}, 150}, Case{"PBNI", {10, 0, 0}, 150}, Case{"STI", {0, -10, 0}, 150},
        Case{"SBNI", {0, 0, 15}, 180}, Case{"PTI", {5, 0, 0}, 225}}) {
    const auto pose = sim::PlatePose::from_angles({2, -1.5, c.distance_mm}, c.angles[0],
                                                  c.angles[1], c.angles[2]);
    const auto img =
        sim::render_plate(f.geometry, *sim::PlateCase::parse(c.name), f.camera, pose, {4, 0, 0, 1});
    const auto r = detector.detect(img.image, k);
    ASSERT_TRUE(r.found) << c.name << ": " << r.failure;
    ASSERT_EQ(r.holes.size(), 2u);
    EXPECT_EQ(r.center_model, "pole");
    for (int h = 0; h < 2; ++h) {
      EXPECT_EQ(r.holes[h].role, img.truth.holes[h].role);
      EXPECT_LT(cv::norm(r.holes[h].center_px - img.truth.holes[h].center_px), 0.1) << c.name;
      EXPECT_GT(r.holes[h].circularity, 0.98);
    }
    ASSERT_TRUE(r.pose.has_value());
    EXPECT_LT(cv::norm(r.pose->tvec_mm - pose.t_mm), 0.3) << c.name;
    EXPECT_LT(rotation_error_deg(r.pose->R(), pose.R), 1.5) << c.name;
    EXPECT_GT(r.confidence, 0.2);
  }
}

TEST(Detector, TiltedCentreIsBetterThanEllipseCentre) {
  Fixture f;
  const mechatag::Detector detector(f.config);
  mechatag::CameraIntrinsics k;
  k.K = f.camera.K();
  const auto pose = sim::PlatePose::from_angles({2, -1.5, 150}, 10, 0, 0);
  const auto img =
      sim::render_plate(f.geometry, *sim::PlateCase::parse("STI"), f.camera, pose, {4, 0, 0, 1});
  const auto r = detector.detect(img.image, k);
  ASSERT_TRUE(r.found);
  const auto& t = img.truth.holes[1];
  EXPECT_GT(cv::norm(r.holes[1].ellipse_center_px - t.center_px), 0.2);  // the bias exists
  EXPECT_LT(cv::norm(r.holes[1].center_px - t.center_px), 0.05);         // and is removed
}

TEST(Detector, NoisyLowContrastBlindPmma) {
  Fixture f;
  const mechatag::Detector detector(f.config);
  mechatag::CameraIntrinsics k;
  k.K = f.camera.K();
  const auto pose = sim::PlatePose::from_angles({2, -1.5, 225}, 0, 5, 0);
  const auto img = sim::render_plate(f.geometry, *sim::PlateCase::parse("PBNI"), f.camera, pose,
                                     {4, 1.5, 0.02, 5});
  const auto r = detector.detect(img.image, k);
  ASSERT_TRUE(r.found) << r.failure;
  for (int h = 0; h < 2; ++h)
    EXPECT_LT(cv::norm(r.holes[h].center_px - img.truth.holes[h].center_px), 0.3);
}

TEST(Detector, NothingToFind) {
  Fixture f;
  const mechatag::Detector detector(f.config);
  const cv::Mat blank(600, 800, CV_8U, cv::Scalar(128));
  const auto r = detector.detect(blank);
  EXPECT_FALSE(r.found);
  EXPECT_FALSE(r.failure.empty());
  EXPECT_GE(r.iterations, 1);
  EXPECT_FALSE(detector.detect(cv::Mat()).found);
}

TEST(DetectorConfig, OverridesAreCheckedAndNamed) {
  Fixture f;
  auto ok = mechatag::apply_detector_overrides(f.config.detector, {{"threshold_step", 20}});
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->threshold_step, 20);
  auto unknown = mechatag::apply_detector_overrides(f.config.detector, {{"thresold", 1}});
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().message.find("thresold"), std::string::npos);
  EXPECT_FALSE(mechatag::apply_detector_overrides(f.config.detector, {{"median_ksize", 4}}).ok());
  EXPECT_FALSE(mechatag::apply_detector_overrides(f.config.detector, {{"canny_low", "x"}}).ok());
  auto bad = f.doc;
  bad["marker"]["holes"][1]["diameter_mm"] = 8.0;
  EXPECT_FALSE(mechatag::parse_mechatag_config(bad, "x").ok());
}

}  // namespace
