// Frame sources on their own: an image folder with bad files in it (each
// named, the next file still read) and the libcamera source on a machine
// without a camera (the camera manager starts, finds nothing, says so).
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "raf/camera/sources.hpp"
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

}  // namespace
}  // namespace raf::camera
