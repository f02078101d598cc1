// The pipeline on frames drawn here (see synthetic_scene.hpp): camera pose
// from the field markers, parts on their plane, outliers, a knocked camera.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "raf/camera/part_pose.hpp"
#include "raf/camera/pipeline.hpp"
#include "synthetic_scene.hpp"
#include "test_data.hpp"

namespace raf::camera {
namespace {

class PipelineTest : public ::testing::Test {
 protected:
  std::unique_ptr<CameraPipeline> make(const Intrinsics& k, bool smoothing = false) {
    PipelineSettings s;
    s.smoothing_enabled = smoothing;
    auto pipeline = CameraPipeline::create(field, parts, k, s);
    EXPECT_TRUE(pipeline.ok());
    return std::move(*pipeline);
  }
  static void expect_pose(const proto::Detections& d, const test::SyntheticCamera& cam, double mm) {
    ASSERT_TRUE(d.pose_valid);
    cv::Matx33d r;
    cv::Rodrigues(cam.rvec, r);
    const cv::Vec3d eye = -(r.t() * cam.tvec);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(d.camera_pose->position_mm[i], eye[i], mm) << i;
    EXPECT_LT(d.camera_pose->reprojection_error_px, 1.0);
  }
  static void expect_parts(const proto::Detections& d,
                           const std::vector<test::SyntheticPart>& truth, double mm, double deg) {
    ASSERT_EQ(d.parts.size(), truth.size());
    for (const auto& t : truth) {
      auto it = std::find_if(d.parts.begin(), d.parts.end(), [&](auto& p) { return p.id == t.id; });
      ASSERT_NE(it, d.parts.end()) << t.id;
      EXPECT_NEAR(it->x_mm, t.x, mm) << t.id;
      EXPECT_NEAR(it->y_mm, t.y, mm) << t.id;
      EXPECT_NEAR(it->z_mm, 65, 1e-9);
      EXPECT_NEAR(std::remainder(it->yaw_deg - t.yaw_deg, 360.0), 0, deg) << t.id;
    }
  }

  const Field field = test::shipped_field();
  const PartsConfig parts = test::shipped_parts();
  const std::vector<test::SyntheticPart> truth = {{40, -350, -250, 65, 0},
                                                  {41, 120, -250, 65, 30},
                                                  {42, 350, 250, 65, -75},
                                                  {43, -580, 250, 65, 179}};
  const Intrinsics k = test::pinhole(1640, 1232, 1357.1);
};

TEST_F(PipelineTest, DiagonalViewPlacesEveryPartAndIgnoresUnknownIds) {
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const cv::Mat image = test::render(field, truth, parts.marker_size_mm, cam, {90, 91});
  auto pipeline = make(k);
  const auto d = pipeline->process(image, 0, 0);
  expect_pose(d, cam, 3.0);
  EXPECT_GE(d.camera_pose->markers_used, 20);
  EXPECT_EQ(d.camera_pose->markers_rejected, 0);
  expect_parts(d, truth, 1.5, 3.0);
  for (const auto& m : d.markers) EXPECT_TRUE(m.id != 90 && m.id != 91) << m.id;
  for (const auto& p : d.parts) EXPECT_EQ(p.smoothing, "raw");
}

TEST_F(PipelineTest, AFramesResultSaysHowFarItGotAndBecomesTheMessageInOnePlace) {
  auto pipeline = make(k, /*smoothing=*/true);
  const cv::Mat blank(k.height, k.width, CV_8UC1, cv::Scalar(128));
  const auto nothing = pipeline->analyse(blank, 0, 0);
  EXPECT_EQ(nothing.state, FrameState::NoMarkers);
  EXPECT_FALSE(nothing.pose);
  EXPECT_TRUE(nothing.parts.empty());
  EXPECT_FALSE(pipeline->to_detections(nothing).pose_valid);

  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const auto image = test::render(field, truth, parts.marker_size_mm, cam);
  const auto r = pipeline->analyse(image, 7, 40'000'000);
  EXPECT_EQ(r.state, FrameState::Posed);
  ASSERT_TRUE(r.pose);
  ASSERT_EQ(r.parts.size(), truth.size());
  EXPECT_GT(r.times.total_ms, 0);
  const auto d = pipeline->to_detections(r);
  EXPECT_EQ(d.frame, 7);
  EXPECT_EQ(d.t_capture_ns, 40'000'000);
  EXPECT_EQ(d.camera_pose->markers_used, r.pose->markers_used);
  ASSERT_EQ(d.parts.size(), r.parts.size());
  for (std::size_t i = 0; i < d.parts.size(); ++i) {
    EXPECT_EQ(d.parts[i].id, r.parts[i].id);
    EXPECT_EQ(d.parts[i].raw_x_mm, r.parts[i].measured.x_mm);
    EXPECT_EQ(d.parts[i].x_mm, r.parts[i].smoothed.x_mm);
    EXPECT_EQ(d.parts[i].smoothing, r.parts[i].smoothing);
    EXPECT_EQ(d.parts[i].smoothing, "new");  // the first sighting of each
  }
  EXPECT_EQ(pipeline->to_detections(r).seq, d.seq + 1);  // numbered as published
}

TEST_F(PipelineTest, OverheadView) {
  const auto cam = test::look_at(k, {0, 0, 1900}, {0, 0, 0});
  auto pipeline = make(k);
  const auto d = pipeline->process(test::render(field, truth, parts.marker_size_mm, cam), 0, 0);
  expect_pose(d, cam, 3.0);
  expect_parts(d, truth, 1.5, 3.0);
}

TEST_F(PipelineTest, KnockedCameraRecoversInTheNextFrame) {
  const auto before = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const auto after = test::look_at(k, {-150, -1350, 1500}, {80, 60, 0});
  auto pipeline = make(k);
  const auto d0 = pipeline->process(test::render(field, truth, parts.marker_size_mm, before), 0, 0);
  expect_pose(d0, before, 3.0);
  const auto d1 =
      pipeline->process(test::render(field, truth, parts.marker_size_mm, after), 1, 33'000'000);
  EXPECT_TRUE(pipeline->detector().last_was_full_search());  // most of the image changed
  expect_pose(d1, after, 3.0);
  expect_parts(d1, truth, 1.5, 3.0);
}

TEST_F(PipelineTest, MisplacedFieldMarkerIsRejected) {
  // Marker 16 at (0, 0) in the config, drawn 60 mm away: the pose must not follow it.
  Field moved = field;
  for (auto& m : moved.markers)
    if (m.id == 16) m.center_mm.x() += 60;
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  auto pipeline = make(k);
  const auto d = pipeline->process(test::render(moved, truth, parts.marker_size_mm, cam), 0, 0);
  expect_pose(d, cam, 3.0);
  EXPECT_EQ(d.camera_pose->markers_rejected, 1);
  expect_parts(d, truth, 1.5, 3.0);
}

TEST_F(PipelineTest, TooFewFieldMarkersMarksThePoseInvalid) {
  Field few = field;
  few.markers.resize(3);  // only three field markers printed
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  auto pipeline = make(k);
  const auto d = pipeline->process(test::render(few, truth, parts.marker_size_mm, cam), 0, 0);
  EXPECT_FALSE(d.pose_valid);
  EXPECT_FALSE(d.camera_pose.has_value());
  EXPECT_TRUE(d.parts.empty());
  EXPECT_GE(d.markers.size(), 6u);  // the markers are still reported
}

TEST_F(PipelineTest, TrackingSkipsFullSearchesAndKeepsTheResults) {
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const cv::Mat image = test::render(field, truth, parts.marker_size_mm, cam);
  auto pipeline = make(k);
  for (int i = 0; i < 6; ++i) {
    const auto d = pipeline->process(image, i, i * 33'000'000LL);
    expect_pose(d, cam, 3.0);
    expect_parts(d, truth, 1.5, 3.0);
  }
  EXPECT_EQ(pipeline->detector().full_searches(), 1);
}

// Whole-frame searches are scheduled in capture time: five seconds of a
// still scene get the same number at 2 fps as at 30 fps, in the frame that
// is due (in_background false) or on the worker (true).
TEST_F(PipelineTest, FullSearchScheduleIsInCaptureTimeNotFrames) {
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const cv::Mat image = test::render(field, truth, parts.marker_size_mm, cam);
  for (const bool in_background : {false, true}) {
    for (const double fps : {2.0, 30.0}) {
      PipelineSettings s;
      s.smoothing_enabled = false;
      s.detector.full_search_interval_ms = 1000;
      s.detector.full_search_in_background = in_background;
      auto pipeline = std::move(CameraPipeline::create(field, parts, k, s).value());
      const int frames = int(std::lround(5 * fps));  // t = 0 .. 5 s - one frame
      for (int i = 0; i < frames; ++i) {
        const auto d = pipeline->process(image, i, std::int64_t(std::llround(i * 1e9 / fps)));
        pipeline->detector().wait_for_background_search();
        ASSERT_EQ(d.parts.size(), truth.size()) << fps << " fps, frame " << i;
      }
      const auto st = pipeline->detector().stats();
      // The first frame, then one due at 1, 2, 3 and 4 s.
      EXPECT_EQ(st.full_searches + st.background_full_searches, 5) << fps << " fps";
      EXPECT_EQ(st.background_full_searches, in_background ? 4 : 0) << fps << " fps";
    }
  }
}

// A part put down on a still scene is reported in the frame it appears,
// found where the image changed (no whole-frame search is due: the
// interval is a minute), at 2 fps and at 30 fps; one hidden for a second is
// found again in the frame it is uncovered.
TEST_F(PipelineTest, APartPutDownOrUncoveredIsReportedInThatFrame) {
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const std::vector<test::SyntheticPart> before(truth.begin(), truth.begin() + 3);
  const cv::Mat without = test::render(field, before, parts.marker_size_mm, cam);
  const cv::Mat with = test::render(field, truth, parts.marker_size_mm, cam);
  for (const double fps : {2.0, 30.0}) {
    PipelineSettings s;
    s.smoothing_enabled = false;
    s.detector.full_search_interval_ms = 60'000;
    auto pipeline = std::move(CameraPipeline::create(field, parts, k, s).value());
    const auto t = [&](int i) { return std::int64_t(std::llround(i * 1e9 / fps)); };
    const int second = int(fps);
    int i = 0;
    for (; i < 3; ++i) EXPECT_EQ(pipeline->process(without, i, t(i)).parts.size(), 3u) << fps;
    // Put down: in this frame, without a full search.
    auto d = pipeline->process(with, i, t(i));
    EXPECT_FALSE(pipeline->detector().last_was_full_search()) << fps;
    expect_parts(d, truth, 1.5, 3.0);
    // Hidden for a second (a robot over it), then uncovered.
    for (++i; i < 4 + second; ++i) EXPECT_EQ(pipeline->process(without, i, t(i)).parts.size(), 3u);
    d = pipeline->process(with, i, t(i));
    EXPECT_FALSE(pipeline->detector().last_was_full_search()) << fps;
    expect_parts(d, truth, 1.5, 3.0);
    EXPECT_EQ(pipeline->detector().full_searches(), 1) << fps;  // the first frame's only
    EXPECT_GE(pipeline->detector().stats().region_searches, 2) << fps;
  }
}

TEST_F(PipelineTest, CaptureTimeGoingBackStartsAgainWithAFullSearch) {
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const cv::Mat image = test::render(field, truth, parts.marker_size_mm, cam);
  auto pipeline = make(k);
  pipeline->process(image, 0, 5'000'000'000);
  pipeline->process(image, 1, 5'100'000'000);
  EXPECT_FALSE(pipeline->detector().last_was_full_search());
  const auto d = pipeline->process(image, 0, 0);  // a recording looped
  EXPECT_TRUE(pipeline->detector().last_was_full_search());
  expect_parts(d, truth, 1.5, 3.0);
}

// The image of a part's 40 mm marker corners through a camera (distorted px).
std::vector<cv::Point2d> marker_corners_seen(const test::SyntheticCamera& cam,
                                             const test::SyntheticPart& p, const Intrinsics& k) {
  std::vector<cv::Point3d> obj;
  for (auto& c : test::part_corners(p, 40)) obj.emplace_back(c[0], c[1], c[2]);
  std::vector<cv::Point2d> img;
  cv::projectPoints(obj, cam.rvec, cam.tvec, camera_matrix(k), dist_coeffs(k), img);
  return img;
}

TEST_F(PipelineTest, PlanarPoseFromExactCornersIsExact) {
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const test::SyntheticPart p{40, 123.4, -56.7, 65, 33};
  const auto img = marker_corners_seen(cam, p, k);
  std::array<cv::Point2f, 4> corners;
  for (int i = 0; i < 4; ++i) corners[i] = img[i];
  auto pose = part_pose_on_plane(corners, k, cam.rvec, cam.tvec, 65, 40);
  ASSERT_TRUE(pose);
  EXPECT_NEAR(pose->x_mm, 123.4, 1e-3);
  EXPECT_NEAR(pose->y_mm, -56.7, 1e-3);
  EXPECT_NEAR(pose->yaw_deg, 33, 1e-3);
  EXPECT_LT(pose->fit_error_mm, 1e-3);
  // The wrong height moves the answer along the ray: the known height matters.
  auto wrong = part_pose_on_plane(corners, k, cam.rvec, cam.tvec, 0, 40);
  ASSERT_TRUE(wrong);
  EXPECT_GT(std::hypot(wrong->x_mm - 123.4, wrong->y_mm + 56.7), 30);
}

// A corner pulled by 2 px (a gripper over it or over the marker's quiet
// zone) moves the part by about a millimetre: the square's fit says so, and
// the gate sets it aside; corner noise as large as the field markers' is kept.
TEST_F(PipelineTest, APartMarkerWithACornerPulledOffItsSquareIsSetAside) {
  const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
  const test::SyntheticPart p{40, 123.4, -56.7, 65, 33};
  const auto img = marker_corners_seen(cam, p, k);
  const double pose_rms_px = 0.2;
  const PartCornerGate gate;
  cv::RNG rng(5);
  int kept = 0;
  for (int trial = 0; trial < 200; ++trial) {
    std::array<cv::Point2f, 4> noisy;
    for (int i = 0; i < 4; ++i)
      noisy[i] = cv::Point2d(img[i].x + rng.gaussian(pose_rms_px / std::sqrt(2.0)),
                             img[i].y + rng.gaussian(pose_rms_px / std::sqrt(2.0)));
    const auto pose = part_pose_on_plane(noisy, k, cam.rvec, cam.tvec, 65, 40);
    ASSERT_TRUE(pose);
    kept += gate.passes(*pose, pose_rms_px);
  }
  EXPECT_EQ(kept, 200) << "corner noise like the field markers' must not set a part aside";

  std::array<cv::Point2f, 4> pulled;
  for (int i = 0; i < 4; ++i) pulled[i] = img[i];
  pulled[2] += cv::Point2f(1.6f, -1.2f);  // 2 px
  const auto pose = part_pose_on_plane(pulled, k, cam.rvec, cam.tvec, 65, 40);
  ASSERT_TRUE(pose);
  EXPECT_GT(std::hypot(pose->x_mm - 123.4, pose->y_mm + 56.7), 0.3) << "the pull moves the part";
  EXPECT_NEAR(pose->fit_error_px, 2.0 * std::sqrt(3.0) / 4.0, 0.15);  // one corner's pull, spread
  EXPECT_FALSE(gate.passes(*pose, pose_rms_px));
  EXPECT_TRUE(PartCornerGate{.min_px = 0}.passes(*pose, pose_rms_px)) << "0 turns the gate off";
}

}  // namespace
}  // namespace raf::camera
