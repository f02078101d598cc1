// Frame sources on their own: an image folder with bad files in it (each
// named, the next file still read), the libcamera source on a machine
// without a camera (the camera manager starts, finds nothing, says so) and
// two paced simulated cameras of one run (one epoch: the same frame stamped
// alike, however far apart they start).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "raf/camera/sources.hpp"
#include "raf/runtime.hpp"
#include "test_data.hpp"

namespace raf::camera {
namespace {

// The source's open() as the message the service shows ("" when it opened).
std::string open_message(raf::camera::FrameSource& source) {
  auto opened = source.open();
  return opened ? "" : opened.error().message;
}

namespace fs = std::filesystem;

void write_bytes(const fs::path& file, const std::vector<unsigned char>& bytes) {
  std::ofstream(file, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
}

TEST(ImageFolderSource, BadFilesAreNamedAndTheNextFileIsRead) {
  const test::TempDir dir("raf-sources");
  const cv::Mat image(48, 64, CV_8UC1, cv::Scalar(77));
  std::vector<unsigned char> jpg, png;
  cv::imencode(".jpg", image, jpg);
  cv::imencode(".png", image, png);
  write_bytes(dir / "a_good.png", png);
  write_bytes(dir / "b_truncated.jpg", {jpg.begin(), jpg.begin() + std::ptrdiff_t(jpg.size() / 2)});
  // Ends like a PNG (IEND) but the inside is garbage: the decoder must say no.
  // (Built at its final size: GCC 12 warns falsely on an insert that grows it.)
  std::vector<unsigned char> garbage(200 + 12, 0x5a);
  std::copy(png.end() - 12, png.end(), garbage.end() - 12);
  write_bytes(dir / "c_garbage.png", garbage);
  write_bytes(dir / "d_empty.png", {});
  write_bytes(dir / "e_good.jpg", jpg);

  auto source = make_source("images:" + dir.path().string(), SourceOptions{});
  ASSERT_TRUE(source.ok());
  ASSERT_EQ(open_message(**source), "");
  std::vector<std::string> events;
  Frame frame;
  for (int i = 0; i < 10; ++i) {
    const ReadStatus status = (*source)->read(frame, 100);
    if (status == ReadStatus::End) break;
    if (status == ReadStatus::Ok) events.push_back("ok " + frame.name);
    if (status == ReadStatus::Skipped) events.push_back("error " + (*source)->error());
    ASSERT_NE(status, ReadStatus::Failed) << (*source)->error();
  }
  ASSERT_EQ(events.size(), 5u);
  EXPECT_EQ(events[0], "ok a_good.png");
  EXPECT_NE(events[1].find("b_truncated.jpg: truncated JPEG"), std::string::npos) << events[1];
  EXPECT_NE(events[2].find("c_garbage.png: cannot decode"), std::string::npos) << events[2];
  EXPECT_NE(events[3].find("d_empty.png: empty file"), std::string::npos) << events[3];
  EXPECT_EQ(events[4], "ok e_good.jpg");
  EXPECT_EQ((*source)->dropped(), 3);
}

TEST(SourceSpec, UnknownKindListsTheKinds) {
  auto source = make_source("webcam:0", SourceOptions{});
  ASSERT_FALSE(source.ok());
  EXPECT_NE(source.error().message.find("libcamera"), std::string::npos);
}

// Skips on a build without libcamera (the source then says so when opened).
std::unique_ptr<FrameSource> libcamera_or_skip(const std::string& spec, std::string& err) {
  auto source = make_source(spec, SourceOptions{});
  EXPECT_TRUE(source.ok()) << source.error().message;
  if (!source) return nullptr;
  err = open_message(**source);
  return std::move(*source);
}

TEST(LibcameraSource, NoCameraHereIsAClearErrorNamingTheCamerasThatExist) {
  std::string err;
  auto source = libcamera_or_skip("libcamera:", err);
  if (err.find("no libcamera support") != std::string::npos) GTEST_SKIP() << err;
  // A machine with a camera opens it instead: a Pi's camera (YUV420) or a
  // UVC webcam that offers YUYV (an MJPEG-only webcam is refused, naming its format).
  if (err.empty()) GTEST_SKIP() << "a libcamera camera exists here";
  EXPECT_EQ(err, "libcamera (first camera): no camera found (cameras: none)");
  Frame frame;
  EXPECT_EQ(source->read(frame, 10), ReadStatus::Failed);
  // Reopening (the service's retry) asks the same camera manager again.
  EXPECT_EQ(open_message(*source), err);
}

TEST(LibcameraSource, AnUnknownIdIsNamedWithTheCamerasThatExist) {
  std::string err;
  auto source = libcamera_or_skip("libcamera:/base/soc/i2c0mux/i2c@1/imx219@10,1640x1232", err);
  if (err.find("no libcamera support") != std::string::npos) GTEST_SKIP() << err;
  EXPECT_NE(err.find("camera '/base/soc/i2c0mux/i2c@1/imx219@10' not found (cameras: "),
            std::string::npos)
      << err;
}

TEST(LibcameraSource, BadSizeIsASpecError) {
  for (const char* spec : {"libcamera:0,0x480", "libcamera:0,big", "libcamera:,99999999999x480",
                           "libcamera:0,640x-480", "libcamera:0,640x480x3", "libcamera:0,x480",
                           "libcamera:0,16385x480"}) {
    auto source = make_source(spec, SourceOptions{});
    ASSERT_FALSE(source.ok()) << spec;
    EXPECT_NE(source.error().message.find("WIDTHxHEIGHT] with 1 to 16384 pixels a side"),
              std::string::npos)
        << source.error().message;
  }
  EXPECT_TRUE(make_source("libcamera:0,16384x480", SourceOptions{}).ok());
}

// A paced sim source's next frame: its number and capture stamp.
std::pair<std::int64_t, std::int64_t> next_paced(FrameSource& source) {
  Frame frame;
  for (int reads = 0; reads < 300; ++reads) {
    const auto status = source.read(frame, 100);
    if (status == ReadStatus::Ok) return {frame.frame, frame.t_capture_ns};
    if (status == ReadStatus::End || status == ReadStatus::Failed) break;
  }
  return {-1, 0};
}

// Each camera process counted its stamps from its own start, so two cameras
// of the demo stamped one simulated frame up to 118 ms apart: with one
// epoch, frame i is stamped epoch + i / (fps * speed) by every camera,
// whenever it started; without one, from its own start.
TEST(SimSource, CamerasOfOneEpochStampTheSameFrameAlike) {
  const std::string scenario =
      "sim:" + (test::config_dir() / "scenarios" / "paper-static-binned.json").string();
  constexpr double kSpeed = 1, kFps = 10;  // the scenario's frame rate (30 frames: 3 s)
  const auto paced = [&](std::int64_t epoch_ns) {
    SourceOptions options;
    options.speed = kSpeed;
    options.config_dir = test::config_dir().string();
    options.epoch_ns = epoch_ns;
    options.loop = epoch_ns != 0;  // a slow machine's renders may outlast the 3 s
    return make_source(scenario, options).value();
  };
  const auto offset = [&](std::int64_t frame) {
    return std::int64_t(double(frame) * 1e9 / (kFps * kSpeed));
  };
  const std::int64_t epoch = raf::wall_ns() + 500'000'000;
  auto first = paced(epoch), second = paced(epoch), own_clock = paced(0);
  ASSERT_EQ(open_message(*own_clock), "");
  const std::int64_t own_start = raf::wall_ns();
  ASSERT_EQ(open_message(*first), "");
  std::this_thread::sleep_for(std::chrono::milliseconds(700));  // the second starts after the epoch
  ASSERT_EQ(open_message(*second), "");
  const auto [own_frame, own_stamp] = next_paced(*own_clock);
  ASSERT_GE(own_frame, 0);
  EXPECT_LE(own_stamp - offset(own_frame), own_start);
  EXPECT_GT(own_stamp - offset(own_frame), own_start - 100'000'000);
  std::vector<std::int64_t> a, b;
  for (int i = 0; i < 4; ++i) {
    for (auto* source : {first.get(), second.get()}) {
      const auto [frame, stamp] = next_paced(*source);
      ASSERT_GE(frame, 0);
      EXPECT_EQ(stamp, epoch + offset(frame)) << "frame " << frame;
      (source == first.get() ? a : b).push_back(frame);
    }
  }
  EXPECT_GT(b.front(), 0) << "the frames due before it started are skipped";
}

// Unpaced (offline), frames keep the scenario's own time, epoch or not
// (raf-camera refuses --epoch-ns without --speed or --realtime).
TEST(SimSource, UnpacedFramesKeepTheScenarioTimeWhateverTheEpoch) {
  SourceOptions options;
  options.config_dir = test::config_dir().string();
  options.epoch_ns = raf::wall_ns();
  auto source =
      make_source("sim:" + (test::config_dir() / "scenarios" / "paper-static-binned.json").string(),
                  options)
          .value();
  ASSERT_EQ(open_message(*source), "");
  Frame frame;
  ASSERT_EQ(source->read(frame, 100), ReadStatus::Ok);
  ASSERT_EQ(source->read(frame, 100), ReadStatus::Ok);
  EXPECT_EQ(frame.frame, 1);
  EXPECT_EQ(frame.t_capture_ns, 100'000'000);  // 10 fps
}

}  // namespace
}  // namespace raf::camera
