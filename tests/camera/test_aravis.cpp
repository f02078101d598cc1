// The Aravis source against arv-fake-gv-camera-0.8 on loopback: frames
// arrive, and with the fake camera's packet loss the incomplete frames are
// counted and dropped while the source keeps delivering.
#include <gtest/gtest.h>

#include <chrono>

#include "process.hpp"
#include "raf/camera/sources.hpp"

namespace raf::camera {
namespace {

namespace fs = std::filesystem;

const char* kFakeCamera = "/usr/bin/arv-fake-gv-camera-0.8";

struct Counts {
  int ok = 0, skipped = 0, failed = 0;
  std::string last_error;
};

Counts read_for(FrameSource& source, std::chrono::milliseconds how_long) {
  Counts c;
  const auto until = std::chrono::steady_clock::now() + how_long;
  Frame f;
  while (std::chrono::steady_clock::now() < until) {
    switch (source.read(f, 100)) {
      case ReadStatus::Ok:
        ++c.ok;
        EXPECT_FALSE(f.image.empty());
        break;
      case ReadStatus::Skipped:
        ++c.skipped;
        c.last_error = source.error();
        break;
      case ReadStatus::Failed:
        ++c.failed;
        c.last_error = source.error();
        break;
      default:
        break;
    }
  }
  return c;
}

std::unique_ptr<FrameSource> open_fake(std::unique_ptr<test::Process>& camera,
                                       std::vector<std::string> extra, const fs::path& dir) {
  std::vector<std::string> argv = {kFakeCamera, "-i", "127.0.0.1"};
  argv.insert(argv.end(), extra.begin(), extra.end());
  camera = std::make_unique<test::Process>(argv, dir / "fake.out", dir / "fake.err");
  auto source = make_aravis_source("127.0.0.1");
  // The fake camera needs a moment to listen.
  std::string err;
  for (int i = 0; i < 50; ++i) {
    err = source->open();
    if (err.empty()) return source;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ADD_FAILURE() << "cannot open the fake camera: " << err;
  return nullptr;
}

class AravisTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kFakeCamera)) GTEST_SKIP() << kFakeCamera << " not installed (aravis-tools)";
    dir = fs::temp_directory_path() / ("raf-aravis-" + std::to_string(getpid()));
    fs::create_directories(dir);
  }
  void TearDown() override { fs::remove_all(dir); }
  fs::path dir;
};

TEST_F(AravisTest, FakeCameraDeliversFrames) {
  std::unique_ptr<test::Process> camera;
  auto source = open_fake(camera, {}, dir);
  ASSERT_TRUE(source);
  const Counts c = read_for(*source, std::chrono::milliseconds(2500));
  EXPECT_GT(c.ok, 3) << c.last_error;
  EXPECT_EQ(c.failed, 0) << c.last_error;
}

TEST_F(AravisTest, LostPacketsAreCountedAndDroppedAndTheSourceLives) {
  std::unique_ptr<test::Process> camera;
  auto source = open_fake(camera, {"-r", "5"}, dir);  // 0.5 % of the stream packets lost
  ASSERT_TRUE(source);
  const Counts c = read_for(*source, std::chrono::milliseconds(4000));
  std::printf("  ok %d, dropped %d (%lld counted), failed %d; last: %s\n", c.ok, c.skipped,
              (long long)source->dropped(), c.failed, c.last_error.c_str());
  EXPECT_GT(c.skipped, 0);
  EXPECT_GT(c.ok, 0);  // complete frames still come through
  EXPECT_EQ(source->dropped(), c.skipped);
  EXPECT_NE(c.last_error.find("incomplete frame"), std::string::npos) << c.last_error;
  EXPECT_EQ(c.failed, 0);
}

TEST_F(AravisTest, CameraGoneIsAFailureThatReopenRecovers) {
  std::unique_ptr<test::Process> camera;
  auto source = open_fake(camera, {}, dir);
  ASSERT_TRUE(source);
  EXPECT_GT(read_for(*source, std::chrono::milliseconds(1000)).ok, 0);
  camera->stop();
  const Counts gone = read_for(*source, std::chrono::milliseconds(4000));
  EXPECT_GT(gone.failed, 0);
  // A new camera process: the source reopens and delivers again.
  source = open_fake(camera, {}, dir);
  ASSERT_TRUE(source);
  EXPECT_GT(read_for(*source, std::chrono::milliseconds(1500)).ok, 0);
}

}  // namespace
}  // namespace raf::camera
