// raf-calibrate on OpenCV's own sample images, against the reference values
// of shared/data/opencv-samples/README.md.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "raf/camera/calibration.hpp"
#include "raf/camera/image_files.hpp"
#include "raf/camera/intrinsics_io.hpp"
#include "raf/camera/view_selector.hpp"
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

// fx, fy within 1 % of 536, cx, cy within 3 px of (342.4, 235.5), RMS < 0.5
// px (shared/data/opencv-samples/README.md).
void expect_left_bounds(const nlohmann::json& j) {
  EXPECT_NEAR(j["fx"].get<double>(), 536.0, 5.36);
  EXPECT_NEAR(j["fy"].get<double>(), 536.0, 5.36);
  EXPECT_NEAR(j["cx"].get<double>(), 342.4, 3.0);
  EXPECT_NEAR(j["cy"].get<double>(), 235.5, 3.0);
  EXPECT_LT(j["rms"].get<double>(), 0.5);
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
  EXPECT_NEAR(k.fx, 536.0, 5.36);
  EXPECT_NEAR(k.fy, 536.0, 5.36);
  EXPECT_NEAR(k.cx, 342.4, 3.0);
  EXPECT_NEAR(k.cy, 235.5, 3.0);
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

// The report's data: every corner's residual in the final model (their RMS is
// OpenCV's per-view error), and each parameter's standard deviation.
TEST(Calibration, ResidualsAndStandardDeviationsForTheReport) {
  CalibrationSettings s;
  cv::Size size;
  auto views = detect_all(test::opencv_samples() / "chessboard", s, size);
  auto r = calibrate(views, size, s);
  ASSERT_TRUE(r.ok()) << r.error().message;
  double sum = 0;
  std::size_t corners = 0;
  for (const auto& v : r->views) {
    ASSERT_EQ(v.residual_px.size(), 54u) << v.name;
    ASSERT_EQ(v.image_px.size(), 54u) << v.name;
    double view_sum = 0;
    for (const auto& d : v.residual_px) view_sum += d.dot(d);
    EXPECT_NEAR(std::sqrt(view_sum / 54), v.rms_px, 1e-4) << v.name;
    if (v.used) sum += view_sum, corners += 54;
  }
  EXPECT_NEAR(std::sqrt(sum / double(corners)), r->intrinsics.rms, 1e-4);
  ASSERT_EQ(r->parameters.size(), 9u);
  const char* names[] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
  for (std::size_t i = 0; i < 9; ++i) {
    EXPECT_EQ(r->parameters[i].name, names[i]);
    EXPECT_GT(r->parameters[i].std_dev, 0) << names[i];
  }
  EXPECT_DOUBLE_EQ(r->parameters[0].value, r->intrinsics.fx);
  // Twelve views of 54 corners pin the focal length to well under 1 % and
  // the principal point to a few pixels.
  EXPECT_LT(r->parameters[0].std_dev, 0.01 * r->intrinsics.fx);
  EXPECT_LT(r->parameters[2].std_dev, 5.0);
  EXPECT_LT(r->parameters[3].std_dev, 5.0);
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
  EXPECT_NEAR(r->intrinsics.fx, 456.5, 0.02 * 456.5);
  EXPECT_NEAR(r->intrinsics.fy, 460.2, 0.02 * 460.2);
}

TEST(Calibration, ChessboardNotFoundIsAnError) {
  cv::Mat blank(480, 640, CV_8UC1, cv::Scalar(128));
  auto v = detect_calibration_view(blank, "blank.png", CalibrationSettings{});
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.error().message.find("blank.png"), std::string::npos);
}

TEST(Calibrate, CommandLineWritesYamlAndJsonSummary) {
  const test::TempDir dir("raf-calibrate");
  const fs::path out = dir / "left.yml";
  test::Process p({test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board",
                   "9x6", "--square-mm", "25", "--images",
                   (test::opencv_samples() / "chessboard").string(), "--out", out.string()},
                  dir / "stdout", dir / "stderr");
  ASSERT_EQ(p.wait(std::chrono::seconds(60)), 0) << p.err();
  auto j = nlohmann::json::parse(p.out());
  expect_left_bounds(j);
  EXPECT_EQ(j["views_used"], 12);
  EXPECT_EQ(j["rejected_views"][0], "left02.jpg");
  EXPECT_EQ(j["per_view_errors"].size(), 13u);
  EXPECT_NE(p.err().find("[13/13]"), std::string::npos);  // progress
  EXPECT_NE(p.err().find("rejected left02.jpg"), std::string::npos);

  auto k = load_intrinsics(out);
  ASSERT_TRUE(k.ok()) << k.error().message;
  EXPECT_EQ(image_size(*k), cv::Size(640, 480));
  EXPECT_NEAR(k->fx, j["fx"].get<double>(), 1e-9);
  EXPECT_NEAR(k->rms, j["rms"].get<double>(), 1e-9);
  EXPECT_EQ(k->dist.size(), 5u);
}

TEST(Calibrate, BadBoardSpecIsAUsageError) {
  const test::TempDir dir("raf-calibrate-bad");
  test::Process p(
      {test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board", "9by6",
       "--square-mm", "25", "--images", dir.path().string(), "--out", (dir / "x.yml").string()},
      dir / "stdout", dir / "stderr");
  EXPECT_EQ(p.wait(std::chrono::seconds(20)), 2);
  EXPECT_NE(p.err().find("--board"), std::string::npos);
}

// Out-of-range numbers and an impossible --save-views folder: a clear error
// naming the option and a usage (2) or runtime (1) exit, never an uncaught
// exception (exit 134), and no output file.
TEST(Calibrate, BadNumbersAndFoldersAreClearErrors) {
  const test::TempDir dir("raf-calibrate-bad-input");
  std::ofstream((dir / "afile").string()) << "a file, not a folder\n";
  const std::string samples = "images:" + (test::opencv_samples() / "chessboard").string();
  struct Case {
    std::vector<std::string> args;
    int exit_code;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--board", "99999999999x6", "--images", dir.path().string()},
       2,
       "--board: expected COLSxROWS with 2 to 200 each (e.g. 9x6), got '99999999999x6'"},
      {{"--board", "9x6", "--source", samples, "--max-frames", "0"},
       2,
       "--max-frames: expected a number of frames >= 1 (leave it out for no limit), got 0"},
      {{"--board", "9x6", "--source", samples, "--max-frames", "-2"}, 2, "got -2"},
      {{"--board", "9x6", "--source", samples, "--save-views", (dir / "afile" / "views").string()},
       1,
       "--save-views " + (dir / "afile" / "views").string() + ": Not a directory"},
      {{"--board", "9x6", "--source", samples, "--save-views", (dir / "afile").string()},
       1,
       "--save-views " + (dir / "afile").string() + ": Not a directory"},
      {{"--board", "9x6", "--source", "libcamera:,99999999999x480"},
       1,
       "with 1 to 16384 pixels a side"},
  };
  for (const auto& c : cases) {
    std::vector<std::string> argv = {test::binary("raf-calibrate").string(),
                                     "--pattern",
                                     "chessboard",
                                     "--square-mm",
                                     "25",
                                     "--out",
                                     (dir / "k.yml").string()};
    argv.insert(argv.end(), c.args.begin(), c.args.end());
    test::Process p(argv, dir / "stdout", dir / "stderr");
    EXPECT_EQ(p.wait(std::chrono::seconds(30)), c.exit_code) << c.args[1] << ": " << p.err();
    EXPECT_NE(p.err().find(c.message), std::string::npos) << p.err();
    EXPECT_TRUE(p.out().empty()) << p.out();
    EXPECT_FALSE(fs::exists(dir / "k.yml"));
  }
}

// A video of sample images, each held for `hold` frames as a hand would
// hold a board still, then moved on (with_board false: a grey frame in
// their place): MJPG in AVI, OpenCV's own writer.
fs::path write_video(const test::TempDir& dir, const std::vector<fs::path>& images, int hold,
                     bool with_board = true) {
  const fs::path file = dir / (with_board ? "board.avi" : "empty.avi");
  cv::VideoWriter writer(file.string(), cv::CAP_OPENCV_MJPEG,
                         cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10, cv::Size(640, 480));
  EXPECT_TRUE(writer.isOpened());
  writer.set(cv::VIDEOWRITER_PROP_QUALITY, 100);
  for (const auto& f : images) {
    cv::Mat image = cv::imread(f.string(), cv::IMREAD_COLOR);
    EXPECT_EQ(image.size(), cv::Size(640, 480)) << f;
    if (!with_board) image = cv::Mat(image.size(), image.type(), cv::Scalar(90, 100, 110));
    for (int i = 0; i < hold; ++i) writer.write(image);
  }
  return file;
}

// The 13 left*.jpg.
fs::path write_left_video(const test::TempDir& dir, int hold, bool with_board = true) {
  return write_video(dir, *list_images(test::opencv_samples() / "chessboard"), hold, with_board);
}

TEST(Calibrate, LiveVideoSourceTakesTheStillViewsAndMatchesTheFolder) {
  const test::TempDir dir("raf-calibrate-video");
  const fs::path video = write_left_video(dir, 5);
  const fs::path out = dir / "video.yml", saved = dir / "views";
  test::Process p({test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board",
                   "9x6", "--square-mm", "25", "--source", "video:" + video.string(), "--out",
                   out.string(), "--save-views", saved.string()},
                  dir / "stdout", dir / "stderr");
  ASSERT_EQ(p.wait(std::chrono::seconds(120)), 0) << p.err();
  auto j = nlohmann::json::parse(p.out());
  std::printf("  %s\n", j.dump().c_str());
  expect_left_bounds(j);
  // At most one view per held image, never one per frame; the images that
  // add no cells nor tilt to those before them are left out (left07, left08
  // and left14 with the default 16x12 cells and 15 degree tilt bins), and
  // left02 is the outlier, as from the folder. The video and its decoding
  // are deterministic, so the count is exact.
  const auto views = j["per_view_errors"].size();
  EXPECT_EQ(views, 10u) << p.err();
  ASSERT_EQ(j["rejected_views"].size(), 1u);
  EXPECT_EQ(j["rejected_views"][0], "frame_000007");  // left02: frames 5-9
  EXPECT_EQ(j["frames_read"], 65);
  EXPECT_EQ(j["frames_with_board"], 65);
  // Coverage is a count of the 16x12 = 192 cells: 101 measured (0.526).
  // Two cells of slack: a JPEG decoder of another version may move a
  // corner on a cell boundary across it.
  EXPECT_NEAR(j["coverage"].get<double>() * 192, 101, 2);
  EXPECT_NE(p.err().find("view " + std::to_string(views) + "/20 taken"), std::string::npos)
      << p.err();
  EXPECT_NE(p.err().find("coverage"), std::string::npos);
  EXPECT_EQ(std::size_t(std::distance(fs::directory_iterator(saved), fs::directory_iterator{})),
            views);
  ASSERT_TRUE(load_intrinsics(out).ok());
}

// An images: source is a live source whose frames never repeat: with
// --still-frames 1 each image is judged on sharpness and coverage alone.
TEST(Calibrate, ImagesSourceWithOneStillFrame) {
  const test::TempDir dir("raf-calibrate-images");
  test::Process p({test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board",
                   "9x6", "--square-mm", "25", "--source",
                   "images:" + (test::opencv_samples() / "chessboard").string(), "--still-frames",
                   "1", "--out", (dir / "k.yml").string()},
                  dir / "stdout", dir / "stderr");
  ASSERT_EQ(p.wait(std::chrono::seconds(60)), 0) << p.err();
  auto j = nlohmann::json::parse(p.out());
  expect_left_bounds(j);
  EXPECT_EQ(j["frames_read"], 13);
  EXPECT_EQ(j["rejected_views"][0], "left02.jpg");  // views keep the file names
}

TEST(Calibrate, LiveSourceStopsAtViewsCount) {
  const test::TempDir dir("raf-calibrate-views");
  const fs::path video = write_left_video(dir, 4);
  test::Process p({test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board",
                   "9x6", "--square-mm", "25", "--source", "video:" + video.string(), "--views",
                   "6", "--out", (dir / "k.yml").string()},
                  dir / "stdout", dir / "stderr");
  ASSERT_EQ(p.wait(std::chrono::seconds(120)), 0) << p.err();
  auto j = nlohmann::json::parse(p.out());
  EXPECT_EQ(j["per_view_errors"].size(), 6u);
  EXPECT_LT(j["frames_read"].get<int>(), 52);
}

TEST(Calibrate, LiveSourceWithoutABoardFailsClearly) {
  const test::TempDir dir("raf-calibrate-empty");
  const fs::path video = write_left_video(dir, 2, false);
  const fs::path out = dir / "k.yml";
  test::Process p(
      {test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board", "9x6",
       "--square-mm", "25", "--source", "video:" + video.string(), "--out", out.string()},
      dir / "stdout", dir / "stderr");
  EXPECT_EQ(p.wait(std::chrono::seconds(60)), 1) << p.err();
  EXPECT_NE(p.err().find("no chessboard 9x6 found in any of the 26 frames"), std::string::npos)
      << p.err();
  EXPECT_TRUE(p.out().empty());
  EXPECT_FALSE(fs::exists(out));
}

// The four ChArUco tutorial views held still: img_02 is the board where
// img_01 had it, at the same tilt (+0 cells, 28/-3 degrees both), so it adds
// nothing and is not taken; three views are too few to calibrate on, and
// the run says so.
TEST(Calibrate, LiveVideoSourceWithACharucoBoardSkipsTheRepeatedView) {
  const test::TempDir dir("raf-calibrate-charuco");
  std::vector<fs::path> images;
  for (const char* name : {"img_00.jpg", "img_01.jpg", "img_02.jpg", "img_03.jpg"})
    images.push_back(test::opencv_samples() / "charuco" / name);
  const fs::path video = write_video(dir, images, 4);
  test::Process p(
      {test::binary("raf-calibrate").string(), "--pattern", "charuco", "--board", "5x7",
       "--square-mm", "40", "--marker-mm", "20", "--dictionary", "DICT_6X6_250", "--source",
       "video:" + video.string(), "--out", (dir / "k.yml").string(), "--log-level", "debug"},
      dir / "stdout", dir / "stderr");
  EXPECT_EQ(p.wait(std::chrono::seconds(120)), 1);
  EXPECT_TRUE(p.out().empty()) << p.out();  // stdout is for the JSON summary only
  const std::string log = p.err();
  // Held frames 0-3, 4-7, 8-11, 12-15: taken at the third still frame of each.
  for (const char* taken :
       {"frame_000002: view 1/20", "frame_000006: view 2/20", "frame_000014: view 3/20"})
    EXPECT_NE(log.find(taken), std::string::npos) << taken << "\n" << log;
  EXPECT_NE(log.find("frame_000010: not taken: adds nothing"), std::string::npos) << log;
  EXPECT_NE(log.find("only 3 usable views (need 4)"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(dir / "k.yml"));
}

TEST(Calibrate, ImagesAndSourceTogetherIsAUsageError) {
  const test::TempDir dir("raf-calibrate-both");
  test::Process p({test::binary("raf-calibrate").string(), "--pattern", "chessboard", "--board",
                   "9x6", "--square-mm", "25", "--images", dir.path().string(), "--source",
                   "video:x.avi", "--out", (dir / "x.yml").string()},
                  dir / "stdout", dir / "stderr");
  EXPECT_NE(p.wait(std::chrono::seconds(20)), 0);
  EXPECT_NE(p.err().find("excludes"), std::string::npos) << p.err();
}

// The selector on its own: a still board is taken once, a moving or
// motion-blurred one never.
class ViewSelection : public ::testing::Test {
 protected:
  void SetUp() override {
    left01 = cv::imread((test::opencv_samples() / "chessboard" / "left01.jpg").string(),
                        cv::IMREAD_GRAYSCALE);
    auto v = detect_calibration_view(left01, "left01", CalibrationSettings{});
    ASSERT_TRUE(v.ok());
    view = *v;
  }
  static CalibrationView shifted(CalibrationView v, float dx) {
    for (auto& p : v.image_px) p.x += dx;
    return v;
  }
  cv::Mat left01;
  CalibrationView view;
};

TEST_F(ViewSelection, AStillBoardIsTakenOnceAfterTheStillFrames) {
  ViewSelector selector(left01.size(), ViewSelectionSettings{});
  std::vector<bool> accepted;
  for (int i = 0; i < 6; ++i) accepted.push_back(selector.offer(left01, view).accepted);
  EXPECT_EQ(accepted, (std::vector<bool>{false, false, true, false, false, false}));
  EXPECT_EQ(selector.accepted(), 1);
  EXPECT_GT(selector.coverage(), 0.1);
  EXPECT_LT(selector.coverage(), 0.9);
}

TEST_F(ViewSelection, AMovingBoardIsNeverTaken) {
  ViewSelector selector(left01.size(), ViewSelectionSettings{});
  for (int i = 0; i < 10; ++i) {
    const auto v = selector.offer(left01, shifted(view, 3.0f * float(i)));
    EXPECT_FALSE(v.accepted) << i;
    EXPECT_EQ(v.reason, "moving");
  }
}

TEST_F(ViewSelection, AMotionBlurredBoardIsRejected) {
  // 15 px of horizontal motion during the exposure.
  cv::Mat blurred;
  cv::blur(left01, blurred, cv::Size(15, 1));
  const double sharp = board_edge_width_px(left01, view.image_px);
  const double smeared = board_edge_width_px(blurred, view.image_px);
  std::printf("  edge width: sharp %.2f px, motion-blurred %.2f px\n", sharp, smeared);
  EXPECT_LT(sharp, ViewSelectionSettings{}.max_edge_width_px);
  EXPECT_GT(smeared, ViewSelectionSettings{}.max_edge_width_px);
  ViewSelector selector(left01.size(), ViewSelectionSettings{});
  ViewVerdict v;
  for (int i = 0; i < 4; ++i) v = selector.offer(blurred, view);
  EXPECT_FALSE(v.accepted);
  EXPECT_EQ(v.reason, "blurred");
}

// Corners on one line (a board seen edge-on, or a bad detection) give IPPE
// no pose: it may report success with NaN, which must not pick a tilt bin.
// With cells not counting (min_new_cells out of reach) only a tilt could
// take a view: the real board is taken for its tilt, the collinear one not.
TEST_F(ViewSelection, CollinearCornersGiveNoTilt) {
  ViewSelectionSettings settings;
  settings.min_new_cells = 1000;
  CalibrationView line = view;
  const cv::Point2f a = view.image_px.front(), b = view.image_px.back();
  for (std::size_t i = 0; i < line.image_px.size(); ++i)
    line.image_px[i] = a + (b - a) * (float(i) / float(line.image_px.size() - 1));
  ViewSelector selector(left01.size(), settings);
  ViewVerdict v;
  for (int i = 0; i < settings.still_frames; ++i) v = selector.offer(left01, line);
  EXPECT_FALSE(v.tilt_known);
  EXPECT_FALSE(v.new_tilt);
  EXPECT_FALSE(v.accepted);
  EXPECT_EQ(v.reason, "adds no cells, and no tilt (no pose from these corners)");
  EXPECT_EQ(selector.accepted(), 0);

  for (int i = 0; i < settings.still_frames; ++i) v = selector.offer(left01, view);
  EXPECT_TRUE(v.tilt_known);
  EXPECT_TRUE(v.accepted) << v.reason;
  EXPECT_EQ(v.reason, "new tilt");
}

TEST_F(ViewSelection, ALostBoardRestartsStillness) {
  ViewSelector selector(left01.size(), ViewSelectionSettings{});
  selector.offer(left01, view);
  selector.offer(left01, view);
  selector.board_lost();
  EXPECT_FALSE(selector.offer(left01, view).accepted);
  EXPECT_FALSE(selector.offer(left01, view).accepted);
  EXPECT_TRUE(selector.offer(left01, view).accepted);
}

}  // namespace
}  // namespace raf::camera
