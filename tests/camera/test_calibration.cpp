// raf-calibrate on OpenCV's own sample images, against the reference values
// of shared/data/opencv-samples/README.md.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "process.hpp"
#include "raf/camera/calibration.hpp"
#include "raf/camera/image_files.hpp"
#include "raf/camera/intrinsics_io.hpp"
#include "test_data.hpp"

namespace raf::camera {
namespace {

namespace fs = std::filesystem;

std::vector<CalibrationView> detect_all(const fs::path& dir, const CalibrationSettings& s,
                                        cv::Size& size) {
  std::vector<CalibrationView> views;
  auto files = list_images(dir);
  EXPECT_TRUE(files.ok());
  for (const auto& f : *files) {
    cv::Mat image = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
    size = image.size();
    auto v = detect_calibration_view(image, f.filename().string(), s);
    EXPECT_TRUE(v.ok()) << v.error().message;
    if (v) views.push_back(*v);
  }
  return views;
}

TEST(Calibration, ChessboardLeftImagesMatchOpenCVReference) {
  CalibrationSettings s;  // 9x6 inner corners, 25 mm
  cv::Size size;
  auto views = detect_all(test::opencv_samples() / "chessboard", s, size);
  ASSERT_EQ(views.size(), 13u);
  // README: left01's first corner (244.405, 94.137).
  ASSERT_EQ(views[0].name, "left01.jpg");
  EXPECT_NEAR(views[0].image_px[0].x, 244.405, 0.05);
  EXPECT_NEAR(views[0].image_px[0].y, 94.137, 0.05);

  auto r = calibrate(views, size, s);
  ASSERT_TRUE(r.ok()) << r.error().message;
  const auto& k = r->intrinsics;
  EXPECT_NEAR(k.fx(), 536.0, 5.36);
  EXPECT_NEAR(k.fy(), 536.0, 5.36);
  EXPECT_NEAR(k.cx(), 342.4, 3.0);
  EXPECT_NEAR(k.cy(), 235.5, 3.0);
  EXPECT_LT(k.rms, 0.5);
  // left02 is the outlier view (1.2 px against 0.15-0.47 px): rejected, and
  // its error in the final model is still reported.
  ASSERT_EQ(r->rejected, std::vector<std::string>{"left02.jpg"});
  EXPECT_EQ(r->views_used, 12);
  for (const auto& v : r->views) {
    if (v.name == "left02.jpg") {
      EXPECT_FALSE(v.used);
      EXPECT_GT(v.rms_px, 0.9);
    } else {
      EXPECT_TRUE(v.used);
      EXPECT_LT(v.rms_px, 0.5);
    }
  }
}

TEST(Calibration, WithoutRejectionTheOutlierStaysAndRmsIsWorse) {
  CalibrationSettings s;
  s.reject_factor = 1e9;
  cv::Size size;
  auto views = detect_all(test::opencv_samples() / "chessboard", s, size);
  auto all = calibrate(views, size, s);
  ASSERT_TRUE(all.ok());
  EXPECT_TRUE(all->rejected.empty());
  EXPECT_EQ(all->views_used, 13);
  // README's rerun: RMS 0.4088 with all 13 views.
  EXPECT_NEAR(all->intrinsics.rms, 0.4088, 0.02);
}

TEST(Calibration, CharucoTutorialImages) {
  CalibrationSettings s;
  s.pattern = Pattern::Charuco;
  s.cols = 5, s.rows = 7, s.square_mm = 40, s.marker_mm = 20, s.dictionary = "DICT_6X6_250";
  cv::Size size;
  // img_00..03 (the folder also holds two detection-only images).
  auto views = detect_all(test::opencv_samples() / "charuco", s, size);
  views.erase(std::remove_if(views.begin(), views.end(),
                             [](const CalibrationView& v) { return v.name.rfind("img_", 0) != 0; }),
              views.end());
  ASSERT_EQ(views.size(), 4u);
  // README: 24/24/22/24 ChArUco corners.
  EXPECT_EQ(views[0].image_px.size(), 24u);
  EXPECT_EQ(views[2].image_px.size(), 22u);
  auto r = calibrate(views, size, s);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_LT(r->intrinsics.rms, 0.25);
  EXPECT_NEAR(r->intrinsics.fx(), 456.5, 0.02 * 456.5);
  EXPECT_NEAR(r->intrinsics.fy(), 460.2, 0.02 * 460.2);
}

TEST(Calibration, ChessboardNotFoundIsAnError) {
  cv::Mat blank(480, 640, CV_8UC1, cv::Scalar(128));
  auto v = detect_calibration_view(blank, "blank.png", CalibrationSettings{});
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.error().message.find("blank.png"), std::string::npos);
}

TEST(Calibrate, CommandLineWritesYamlAndJsonSummary) {
  const fs::path dir = fs::temp_directory_path() / ("raf-calibrate-" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path out = dir / "left.yml";
  test::Process p({test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board",
                   "9x6", "--square-mm", "25", "--images",
                   (test::opencv_samples() / "chessboard").string(), "--out", out.string()},
                  dir / "stdout", dir / "stderr");
  ASSERT_EQ(p.wait(std::chrono::seconds(60)), 0) << p.err();
  auto j = nlohmann::json::parse(p.out());
  EXPECT_NEAR(j["fx"].get<double>(), 536.0, 5.36);
  EXPECT_NEAR(j["cy"].get<double>(), 235.5, 3.0);
  EXPECT_LT(j["rms"].get<double>(), 0.5);
  EXPECT_EQ(j["views_used"], 12);
  EXPECT_EQ(j["rejected_views"][0], "left02.jpg");
  EXPECT_EQ(j["per_view_errors"].size(), 13u);
  EXPECT_NE(p.err().find("[13/13]"), std::string::npos);  // progress
  EXPECT_NE(p.err().find("rejected left02.jpg"), std::string::npos);

  auto k = load_intrinsics(out);
  ASSERT_TRUE(k.ok()) << k.error().message;
  EXPECT_EQ(k->image_size, cv::Size(640, 480));
  EXPECT_NEAR(k->fx(), j["fx"].get<double>(), 1e-9);
  EXPECT_NEAR(k->rms, j["rms"].get<double>(), 1e-9);
  EXPECT_EQ(k->dist_coeffs.total(), 5u);
  fs::remove_all(dir);
}

TEST(Calibrate, BadBoardSpecIsAUsageError) {
  const fs::path dir =
      fs::temp_directory_path() / ("raf-calibrate-bad-" + std::to_string(getpid()));
  fs::create_directories(dir);
  test::Process p(
      {test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board", "9by6",
       "--square-mm", "25", "--images", dir.string(), "--out", (dir / "x.yml").string()},
      dir / "stdout", dir / "stderr");
  EXPECT_EQ(p.wait(std::chrono::seconds(20)), 2);
  EXPECT_NE(p.err().find("--board"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace raf::camera
