// The camera service in-process, on a ManualTime: what goes out for each
// step of a real image-folder source (stamps from the service's own time, a
// status once a second of it, a bad file passed over), a source that is not
// there (retries with a growing back-off, each one a status), and intrinsics
// that do not fit the frames (an error, nothing published). No sockets and
// no sleeps: raf-camera's main only moves these messages onto ZeroMQ.
#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "raf/camera/service.hpp"
#include "raf/camera/sources.hpp"
#include "synthetic_scene.hpp"
#include "test_data.hpp"

namespace raf::camera {
namespace {

namespace fs = std::filesystem;

struct Collected final : Output {
  std::vector<proto::Detections> detections_out;
  std::vector<proto::CameraStatus> statuses;
  void detections(const proto::Detections& d) override { detections_out.push_back(d); }
  void status(const proto::CameraStatus& s) override { statuses.push_back(s); }
};

class CameraServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    frames = dir / "frames";
    fs::create_directories(frames);
    const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
    const cv::Mat image = test::render(field, truth, parts.marker_size_mm, cam, {90});
    cv::imwrite((frames / "f000.png").string(), image);
    std::ofstream(frames / "f001.png") << "not a png";
    cv::imwrite((frames / "f002.png").string(), image);
    std::ofstream(frames / "timestamps.txt") << "f000.png 1000\nf001.png 34000\nf002.png 67000\n";
  }

  CameraService service(const std::string& spec, const Intrinsics& intrinsics) {
    auto source = make_source(spec, SourceOptions{});
    EXPECT_TRUE(source.ok()) << source.error().message;
    auto pipeline = CameraPipeline::create(field, parts, intrinsics, PipelineSettings{});
    EXPECT_TRUE(pipeline.ok()) << pipeline.error().message;
    return CameraService(std::move(*source), std::move(*pipeline), "cam0", time);
  }

  const test::TempDir dir{"raf-camera-service"};
  fs::path frames;
  ManualTime time;
  const Intrinsics k = test::pinhole(1640, 1232, 1357.1);
  const Field field = test::shipped_field();
  const PartsConfig parts = test::shipped_parts();
  const std::vector<test::SyntheticPart> truth = {{40, -350, -250, 65, 0}};
};

TEST_F(CameraServiceTest, EachFrameGoesOutStampedByTheServicesTimeAndABadFileIsPassedOver) {
  auto s = service("images:" + frames.string(), k);
  const std::int64_t t0 = time.wall_ns();
  Collected out;
  std::vector<Step::Kind> kinds;
  std::string warning;
  for (int i = 0; i < 4; ++i) {
    auto step = s.step(out);
    ASSERT_TRUE(step.ok()) << step.error().message;
    kinds.push_back(step->kind);
    if (!step->warning.empty()) warning = step->warning;
    time.advance(400'000'000);  // 0.4 s a step
  }
  EXPECT_EQ(kinds, (std::vector<Step::Kind>{Step::Kind::Frame, Step::Kind::Nothing,
                                            Step::Kind::Frame, Step::Kind::Ended}));
  EXPECT_NE(warning.find("f001.png"), std::string::npos) << warning;
  ASSERT_EQ(out.detections_out.size(), 2u);
  const auto& first = out.detections_out[0];
  EXPECT_EQ(first.t_capture_ns, 1000);  // from timestamps.txt
  EXPECT_EQ(first.stamp_ns, t0);
  EXPECT_EQ(out.detections_out[1].stamp_ns - first.stamp_ns, 800'000'000);
  EXPECT_TRUE(first.pose_valid);
  ASSERT_EQ(first.parts.size(), 1u);
  EXPECT_EQ(first.parts[0].id, 40);
  EXPECT_NEAR(first.parts[0].x_mm, -350, 5);
  EXPECT_NEAR(first.parts[0].y_mm, -250, 5);
  // On opening, the first periodic one (then due again a second of the
  // service's time later), and the end at the fourth step, 1.2 s on.
  ASSERT_EQ(out.statuses.size(), 3u);
  EXPECT_EQ(out.statuses[0].message, "source open");
  EXPECT_EQ(out.statuses[1].message, "ok");
  EXPECT_EQ(out.statuses[2].message, "source ended");
  EXPECT_EQ(out.statuses[2].stamp_ns - t0, 1'200'000'000);
  EXPECT_EQ(out.statuses[2].frames, 2);
  EXPECT_EQ(out.statuses[2].dropped, 1);
  for (std::size_t i = 1; i < out.statuses.size(); ++i)
    EXPECT_EQ(out.statuses[i].seq, out.statuses[i - 1].seq + 1);
}

TEST_F(CameraServiceTest, AMissingSourceIsRetriedWithAGrowingBackOffEachOneReported) {
  auto s = service("images:" + (dir / "not-here").string(), k);
  Collected out;
  std::vector<std::int64_t> waits;
  for (int i = 0; i < 8; ++i) {
    auto step = s.step(out);
    ASSERT_TRUE(step.ok()) << step.error().message;
    ASSERT_EQ(step->kind, Step::Kind::Retry);
    waits.push_back(step->retry_in_ms);
    EXPECT_NE(step->warning.find("not-here"), std::string::npos) << step->warning;
  }
  EXPECT_EQ(waits, (std::vector<std::int64_t>{100, 200, 400, 800, 1600, 3200, 5000, 5000}));
  ASSERT_EQ(out.statuses.size(), 8u);
  EXPECT_FALSE(out.statuses[0].ok);
  EXPECT_EQ(out.statuses[0].retry_in_ms, 100);
  EXPECT_TRUE(out.detections_out.empty());
}

TEST_F(CameraServiceTest, IntrinsicsOfAnotherSizeAreAConfigErrorAndNothingIsPublished) {
  auto s = service("images:" + frames.string(), test::pinhole(1280, 960, 1000));
  Collected out;
  auto step = s.step(out);
  ASSERT_FALSE(step.ok());
  EXPECT_EQ(step.error().code, ErrorCode::Config);
  EXPECT_EQ(exit_code(step.error()), 2);
  EXPECT_NE(step.error().message.find("1280x960"), std::string::npos) << step.error().message;
  EXPECT_NE(step.error().message.find("1640x1232"), std::string::npos) << step.error().message;
  EXPECT_TRUE(out.detections_out.empty());
  ASSERT_FALSE(out.statuses.empty());
  EXPECT_FALSE(out.statuses.back().ok);
}

}  // namespace
}  // namespace raf::camera
