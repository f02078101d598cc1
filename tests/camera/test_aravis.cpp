// The Aravis source against arv-fake-gv-camera-0.8 on loopback: frames
// arrive, and with the fake camera's packet loss the incomplete frames are
// counted and dropped while the source keeps delivering; raf-camera itself
// on the lossy camera publishes detections and counts the drops.
#include <gtest/gtest.h>

#include <chrono>
#include <zmq.hpp>

#include "raf/camera/sources.hpp"
#include "raf/proto/detections.hpp"
#include "raf/zmq_util.hpp"
#include "test_data.hpp"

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
                                       std::vector<std::string> extra, const test::TempDir& dir) {
  std::vector<std::string> argv = {kFakeCamera, "-i", "127.0.0.1"};
  argv.insert(argv.end(), extra.begin(), extra.end());
  camera = std::make_unique<test::Process>(argv, dir / "fake.out", dir / "fake.err");
  auto source = make_aravis_source("127.0.0.1");
  // The fake camera needs a moment to listen.
  std::string err;
  for (int i = 0; i < 50; ++i) {
    auto opened = source->open();
    if (opened) return source;
    err = opened.error().message;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ADD_FAILURE() << "cannot open the fake camera: " << err;
  return nullptr;
}

class AravisTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kFakeCamera)) GTEST_SKIP() << kFakeCamera << " not installed (aravis-tools)";
  }
  const test::TempDir dir{"raf-aravis"};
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

// The whole service on a camera that loses 0.5 % of its packets: complete
// frames go through the pipeline and are published, incomplete ones are
// counted in camera.status "dropped", and the process lives on.
TEST_F(AravisTest, ServiceOnALossyCameraPublishesCountsDropsAndLives) {
  std::unique_ptr<test::Process> camera;
  ASSERT_TRUE(open_fake(camera, {"-r", "5"}, dir));  // the camera is up; the probe closes
  test::write_pinhole_yaml(dir / "k.yml", 512, 512, 600);
  const std::string endpoint = "tcp://127.0.0.1:" + std::to_string(30000 + getpid() % 2000);
  zmq::context_t ctx;
  auto sub = make_socket(ctx, zmq::socket_type::sub, ZmqSettings{});
  sub.set(zmq::sockopt::subscribe, "");
  sub.connect(endpoint);
  test::Process service({test::binary("raf-camera").string(), "--source", "aravis:127.0.0.1",
                         "--intrinsics", (dir / "k.yml").string(), "--pub", endpoint},
                        dir / "service.out", dir / "service.err");
  int detections = 0;
  std::int64_t dropped = 0, frames = 0;
  bool ok = false;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while ((dropped == 0 || detections < 5) && std::chrono::steady_clock::now() < until) {
    auto r = recv_topic_message(sub, std::chrono::milliseconds(100));
    if (r.status != RecvStatus::Ok) continue;
    if (r.message.topic == "detections") {
      ASSERT_TRUE(proto::decode<proto::Detections>(r.message.body));
      ++detections;
    } else if (r.message.topic == "camera.status") {
      auto st = proto::decode<proto::CameraStatus>(r.message.body);
      ASSERT_TRUE(st);
      ok = ok || st->ok;
      dropped = std::max(dropped, st->dropped);
      frames = std::max(frames, st->frames);
    }
  }
  std::printf("  detections received %d, status: frames %lld, dropped %lld\n", detections,
              (long long)frames, (long long)dropped);
  EXPECT_GE(detections, 5) << service.out();
  EXPECT_GT(dropped, 0) << service.out();
  EXPECT_TRUE(ok);
  const std::string log = service.err();  // the log
  EXPECT_NE(log.find("incomplete frame"), std::string::npos) << log;
  EXPECT_EQ(service.wait(std::chrono::milliseconds(0)), -1);  // alive
  EXPECT_EQ(service.stop(), 0);
}

}  // namespace
}  // namespace raf::camera
