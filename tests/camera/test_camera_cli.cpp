// raf-camera as a process: the offline --jsonl mode on an image folder
// (timestamps, a truncated file, an unknown id) and the live service on
// ZeroMQ (detections per frame, camera.status when the source fails, stop
// on SIGTERM within a second).
#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <zmq.hpp>

#include "raf/proto/detections.hpp"
#include "raf/runtime.hpp"
#include "raf/zmq_util.hpp"
#include "synthetic_scene.hpp"
#include "test_data.hpp"

namespace raf::camera {
namespace {

namespace fs = std::filesystem;

class CameraCli : public ::testing::Test {
 protected:
  void SetUp() override {
    frames = dir / "frames";
    fs::create_directories(frames);
    const Intrinsics k = test::pinhole(1640, 1232, 1357.1);
    const auto cam = test::look_at(k, {-300, -1500, 1400}, {0, 0, 0});
    const cv::Mat image = test::render(field, truth, parts.marker_size_mm, cam, {90});
    cv::imwrite((frames / "f000.png").string(), image);
    cv::imwrite((frames / "f001.png").string(), image);
    // f002.png: cut in half, as by a crashed writer.
    std::vector<unsigned char> png;
    cv::imencode(".png", image, png);
    std::ofstream((frames / "f002.png").string(), std::ios::binary)
        .write(reinterpret_cast<const char*>(png.data()), std::streamsize(png.size() / 2));
    cv::imwrite((frames / "f003.png").string(), image);
    std::ofstream(frames / "timestamps.txt") << "f000.png 1000\nf001.png 34000\nf002.png 67000\n"
                                                "f003.png 100000\n";
    intrinsics = dir / "k.yml";
    test::write_pinhole_yaml(intrinsics, 1640, 1232, 1357.1);
  }
  // camera.status messages of a live raf-camera on `spec` (at most `count`
  // within 10 s); the process must still be running after them.
  std::vector<proto::CameraStatus> live_statuses(const std::string& spec, std::size_t count,
                                                 std::string* err = nullptr) {
    const std::string endpoint = "tcp://127.0.0.1:" + std::to_string(28000 + getpid() % 2000);
    zmq::context_t ctx;
    auto sub = make_socket(ctx, zmq::socket_type::sub, ZmqSettings{});
    sub.set(zmq::sockopt::subscribe, "camera.status");
    sub.connect(endpoint);
    test::Process p({test::binary("raf-camera").string(), "--source", spec, "--intrinsics",
                     intrinsics.string(), "--pub", endpoint},
                    dir / "out", dir / "err");
    std::vector<proto::CameraStatus> seen;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (seen.size() < count && std::chrono::steady_clock::now() < until) {
      auto r = recv_topic_message(sub, std::chrono::milliseconds(100));
      if (r.status != RecvStatus::Ok) continue;
      auto st = proto::decode<proto::CameraStatus>(r.message.body);
      EXPECT_TRUE(st);
      if (st) seen.push_back(*st);
    }
    EXPECT_EQ(p.wait(std::chrono::milliseconds(0)), -1);  // still alive
    EXPECT_EQ(p.stop(), 0);
    if (err) *err = p.err();
    return seen;
  }

  const test::TempDir dir{"raf-camera-cli"};
  fs::path frames, intrinsics;
  const Field field = test::shipped_field();
  const PartsConfig parts = test::shipped_parts();
  const std::vector<test::SyntheticPart> truth = {{40, -350, -250, 65, 0}, {41, 120, -250, 65, 30}};
};

TEST_F(CameraCli, OfflineJsonlOneLinePerFrameAndATruncatedFileIsNamed) {
  test::Process p({test::binary("raf-camera").string(), "--source", "images:" + frames.string(),
                   "--intrinsics", intrinsics.string(), "--no-smoothing", "--jsonl", "-"},
                  dir / "out", dir / "err");
  ASSERT_EQ(p.wait(std::chrono::seconds(60)), 0) << p.err();
  EXPECT_NE(p.err().find("f002.png"), std::string::npos) << p.err();
  EXPECT_NE(p.err().find("truncated"), std::string::npos) << p.err();
  std::istringstream lines(p.out());
  std::string line;
  std::vector<proto::Detections> out;
  while (std::getline(lines, line)) {
    auto d = proto::decode<proto::Detections>(line);  // validated against the schema
    ASSERT_TRUE(d) << d.error().message;
    out.push_back(*d);
    auto j = nlohmann::json::parse(line);
    for (const auto& part : j["parts"])
      for (const char* key : {"id", "x_mm", "y_mm", "z_mm", "yaw_deg", "smoothing"})
        EXPECT_TRUE(part.contains(key));
  }
  ASSERT_EQ(out.size(), 3u);  // f000, f001, f003
  EXPECT_EQ(out[0].source_name, "f000.png");
  EXPECT_EQ(out[2].source_name, "f003.png");
  EXPECT_EQ(out[1].t_capture_ns, 34000);
  EXPECT_EQ(out[2].t_capture_ns, 100000);
  for (const auto& d : out) {
    EXPECT_TRUE(d.pose_valid);
    ASSERT_EQ(d.parts.size(), 2u);
    for (const auto& part : d.parts) {
      const auto& t = part.id == 40 ? truth[0] : truth[1];
      EXPECT_NEAR(part.x_mm, t.x, 1.5);
      EXPECT_NEAR(part.y_mm, t.y, 1.5);
      EXPECT_EQ(part.smoothing, "raw");
    }
    for (const auto& m : d.markers) EXPECT_NE(m.id, 90);  // unknown id ignored
  }
}

// Intrinsics for 800-wide images on 1640-wide frames were rescaled without a
// word and a part came out 400 mm off with the pose valid: now refused,
// naming both sizes. An exact binning (3280x2464 for 1640x1232) still holds.
TEST_F(CameraCli, IntrinsicsOfAnotherSizeAreRefusedNamingBothSizes) {
  const auto wrong = dir / "k800.yml";
  test::write_pinhole_yaml(wrong, 800, 601, 662.0);
  test::Process p({test::binary("raf-camera").string(), "--source", "images:" + frames.string(),
                   "--intrinsics", wrong.string(), "--jsonl", "-"},
                  dir / "out", dir / "err");
  EXPECT_EQ(p.wait(std::chrono::seconds(60)), 1) << p.err();
  EXPECT_NE(p.err().find("800x601"), std::string::npos) << p.err();
  EXPECT_NE(p.err().find("1640x1232"), std::string::npos) << p.err();
  EXPECT_EQ(p.out(), "") << "no detections from intrinsics of another size";

  const auto binned = dir / "k3280.yml";
  test::write_pinhole_yaml(binned, 3280, 2464, 2714.2);
  test::Process q({test::binary("raf-camera").string(), "--source", "images:" + frames.string(),
                   "--intrinsics", binned.string(), "--no-smoothing", "--jsonl", "-"},
                  dir / "out2", dir / "err2");
  EXPECT_EQ(q.wait(std::chrono::seconds(60)), 0) << q.err();
}

// NaN or inf in the file, and a file nested deep enough to crash OpenCV's
// recursive YAML parser, are refused by name before anything runs.
TEST_F(CameraCli, NonFiniteOrDeeplyNestedIntrinsicsAreRefused) {
  struct Case {
    std::string name, text, says;
  };
  std::string nested = "%YAML:1.0\n---\nimage_width: 1640\nx: ";
  for (int i = 0; i < 100000; ++i) nested += "[";
  std::string dashes = "%YAML:1.0\n---\nx:\n";
  for (int i = 0; i < 2000; ++i) dashes += "- ";
  dashes += "1\n";
  std::ifstream good_in(intrinsics);
  const std::string good((std::istreambuf_iterator<char>(good_in)), {});
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string t = good;
    t.replace(t.find(from), from.size(), to);
    return t;
  };
  for (const Case& c : std::vector<Case>{
           {"nan.yml", replace("1357.1", ".nan"), "camera_matrix: a value is not finite"},
           {"inf.yml", replace("0., 0., 0., 0., 0.", "0., .inf, 0., 0., 0."),
            "distortion_coefficients: a value is not finite"},
           {"width.yml", replace("image_width: 1640", "image_width: 1e20"),
            "image_width/image_height"},
           {"nested.yml", nested, "nested deeper than 32 levels"},
           {"dashes.yml", dashes, "nested deeper than 32 levels"},
       }) {
    const auto file = dir / c.name;
    std::ofstream(file) << c.text;
    test::Process p({test::binary("raf-camera").string(), "--source", "images:" + frames.string(),
                     "--intrinsics", file.string(), "--jsonl", "-"},
                    dir / "out", dir / "err");
    const int code = p.wait(std::chrono::seconds(30));
    EXPECT_TRUE(code == 1 || code == 2) << c.name << ": exit " << code;  // not a crash (128+)
    EXPECT_NE(p.err().find(c.says), std::string::npos) << c.name << ": " << p.err();
  }
}

TEST_F(CameraCli, OfflineWithoutTimestampsUsesFps) {
  fs::remove(frames / "timestamps.txt");
  fs::remove(frames / "f002.png");
  test::Process p(
      {test::binary("raf-camera").string(), "--source", "images:" + frames.string(), "--intrinsics",
       intrinsics.string(), "--fps", "10", "--jsonl", (dir / "out.jsonl").string()},
      dir / "out", dir / "err");
  ASSERT_EQ(p.wait(std::chrono::seconds(60)), 0) << p.err();
  std::ifstream in(dir / "out.jsonl");
  std::string line;
  std::vector<std::int64_t> stamps;
  std::vector<std::string> states;
  while (std::getline(in, line)) {
    auto d = proto::decode<proto::Detections>(line);
    ASSERT_TRUE(d);
    stamps.push_back(d->t_capture_ns);
    states.push_back(d->parts.at(0).smoothing);
  }
  EXPECT_EQ(stamps, (std::vector<std::int64_t>{0, 100'000'000, 200'000'000}));
  EXPECT_EQ(states[0], "new");  // smoothing on by default
  EXPECT_EQ(states[1], "stationary");
}

TEST_F(CameraCli, LivePublishesDetectionsAndStopsOnSigterm) {
  const std::string endpoint = "tcp://127.0.0.1:" + std::to_string(26000 + getpid() % 2000);
  zmq::context_t ctx;
  auto sub = make_socket(ctx, zmq::socket_type::sub, ZmqSettings{});
  sub.set(zmq::sockopt::subscribe, "");
  sub.connect(endpoint);
  test::Process p({test::binary("raf-camera").string(), "--source", "images:" + frames.string(),
                   "--intrinsics", intrinsics.string(), "--loop", "--pub", endpoint},
                  dir / "out", dir / "err");
  int detections = 0, statuses = 0;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while ((detections < 3 || statuses < 1) && std::chrono::steady_clock::now() < until) {
    auto r = recv_topic_message(sub, std::chrono::milliseconds(100));
    if (r.status != RecvStatus::Ok) continue;
    if (r.message.topic == "detections") {
      auto d = proto::decode<proto::Detections>(r.message.body);
      ASSERT_TRUE(d) << d.error().message;
      EXPECT_TRUE(d->pose_valid);
      ++detections;
    } else if (r.message.topic == "camera.status") {
      ASSERT_TRUE(proto::decode<proto::CameraStatus>(r.message.body));
      ++statuses;
    }
  }
  EXPECT_GE(detections, 3);
  EXPECT_GE(statuses, 1);
  const auto t0 = std::chrono::steady_clock::now();
  p.signal(SIGTERM);
  EXPECT_EQ(p.wait(std::chrono::milliseconds(1500)), 0) << p.err();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(1500));
}

// A stop while the service waits to retry a source: main leaves at once,
// while the thread that enforces the one-second stop wakes. That thread
// once wrote into the notifier's status string after exit() had destroyed
// it (heap corruption at exit; under AddressSanitizer 4 runs in 20 of the
// old binary reported a heap-use-after-free). Every stop must be exit 0.
TEST_F(CameraCli, StopsCleanlyWhileWaitingToRetryASource) {
  for (int i = 0; i < 6; ++i) {
    const auto seen = live_statuses("images:" + (dir / "not-here").string(), 1 + i % 2);
    ASSERT_FALSE(seen.empty());
    EXPECT_FALSE(seen[0].ok);
  }
}

TEST_F(CameraCli, LiveReportsAFailingSourceWithRetry) {
  const auto seen = live_statuses("video:" + (dir / "no-such-video.mp4").string(), 2);
  ASSERT_GE(seen.size(), 2u);
  EXPECT_FALSE(seen[0].ok);
  EXPECT_NE(seen[0].message.find("no-such-video.mp4"), std::string::npos) << seen[0].message;
  ASSERT_TRUE(seen[1].retry_in_ms.has_value());
  EXPECT_GT(*seen[1].retry_in_ms, *seen[0].retry_in_ms);  // back-off grows
}

// No camera on this machine: libcamera's camera manager starts and finds
// none; the service says so on camera.status and keeps retrying, as for a
// camera that vanished.
TEST_F(CameraCli, LiveLibcameraWithoutACameraReportsAndRetries) {
  std::string err;
  const auto seen = live_statuses("libcamera:", 2, &err);
  ASSERT_GE(seen.size(), 2u) << err;
  if (seen[0].message.find("no libcamera support") != std::string::npos)
    GTEST_SKIP() << seen[0].message;
  for (const auto& st : seen) {
    EXPECT_FALSE(st.ok);
    EXPECT_EQ(st.message, "libcamera (first camera): no camera found (cameras: none)");
    EXPECT_EQ(st.source, "libcamera (first camera)");
  }
  ASSERT_TRUE(seen[0].retry_in_ms && seen[1].retry_in_ms);
  EXPECT_GT(*seen[1].retry_in_ms, *seen[0].retry_in_ms);
}

// Bad numbers on the command line are usage errors (exit 2) that name the
// option, never an uncaught std::stoi exception (exit 134).
TEST_F(CameraCli, OutOfRangeNumbersAreUsageErrors) {
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--source", "libcamera:,99999999999x480"},
       "expected libcamera:[ID][,WIDTHxHEIGHT] with 1 to 16384 pixels a side"},
      {{"--source", "libcamera:0,640x99999999999999999999"}, "with 1 to 16384 pixels a side"},
      {{"--source", "images:" + frames.string(), "--max-frames", "0"},
       "--max-frames: expected a number of frames >= 1"},
      {{"--source", "images:" + frames.string(), "--max-frames", "-5"},
       "--max-frames: expected a number of frames >= 1"},
      // config/cameras.json: a profile that does not exist, one for another
      // kind of source.
      {{"--source", "images:" + frames.string(), "--camera", "pi-v9"},
       "unknown camera profile 'pi-v9' (known: files, gige-1920,"},
      {{"--source", "images:" + frames.string(), "--camera", "pi-v2-binned"},
       "--camera pi-v2-binned: a camera for libcamera: sources, but --source is images:"},
  };
  for (const auto& c : cases) {
    std::vector<std::string> argv = {test::binary("raf-camera").string(), "--intrinsics",
                                     intrinsics.string(), "--jsonl", "-"};
    argv.insert(argv.end(), c.args.begin(), c.args.end());
    test::Process p(argv, dir / "out", dir / "err");
    EXPECT_EQ(p.wait(std::chrono::seconds(30)), 2) << c.args[1] << ": " << p.err();
    EXPECT_NE(p.err().find(c.message), std::string::npos) << p.err();
    EXPECT_TRUE(p.out().empty()) << p.out();
  }
}

}  // namespace
// Tests only: --test-stamp-offset-s moves every stamp the camera makes (as a
// host whose clock is off) and --test-stamp-step-s steps them from a frame on;
// camera.status says so and gives the capture-to-publish age in its own clock.
TEST_F(CameraCli, TestStampOffsetMovesEveryStampAndStatusShowsIt) {
  auto offline = [&](std::vector<std::string> extra) {
    std::vector<std::string> argv = {test::binary("raf-camera").string(),
                                     "--source",
                                     "images:" + frames.string(),
                                     "--intrinsics",
                                     intrinsics.string(),
                                     "--jsonl",
                                     "-"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    test::Process p(argv, dir / "out", dir / "err");
    EXPECT_EQ(p.wait(std::chrono::seconds(60)), 0) << p.err();
    std::vector<std::int64_t> stamps;
    std::istringstream lines(p.out());
    for (std::string line; std::getline(lines, line);) {
      auto d = proto::decode<proto::Detections>(line);
      EXPECT_TRUE(d);
      if (d) stamps.push_back(d->t_capture_ns);
    }
    return stamps;
  };
  const auto plain = offline({});
  const auto moved = offline({"--test-stamp-offset-s", "0.5", "--test-stamp-step-s", "30",
                              "--test-stamp-step-at-frame", "2"});
  ASSERT_EQ(plain.size(), 3u);
  ASSERT_EQ(moved.size(), 3u);
  EXPECT_EQ(moved[0] - plain[0], 500'000'000);     // f000
  EXPECT_EQ(moved[1] - plain[1], 500'000'000);     // f001
  EXPECT_EQ(moved[2] - plain[2], 30'500'000'000);  // f003: after the step

  const std::string endpoint = "tcp://127.0.0.1:" + std::to_string(30000 + getpid() % 2000);
  zmq::context_t ctx;
  auto sub = make_socket(ctx, zmq::socket_type::sub, ZmqSettings{});
  sub.set(zmq::sockopt::subscribe, "");
  sub.connect(endpoint);
  test::Process p(
      {test::binary("raf-camera").string(), "--source", "images:" + frames.string(), "--intrinsics",
       intrinsics.string(), "--loop", "--pub", endpoint, "--test-stamp-offset-s", "3600"},
      dir / "out", dir / "err");
  std::optional<proto::CameraStatus> status;
  std::optional<std::int64_t> stamp_ahead_ns;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while ((!status || !stamp_ahead_ns) && std::chrono::steady_clock::now() < until) {
    auto r = recv_topic_message(sub, std::chrono::milliseconds(100));
    if (r.status != RecvStatus::Ok) continue;
    if (r.message.topic == "detections") {
      auto d = proto::decode<proto::Detections>(r.message.body);
      ASSERT_TRUE(d);
      stamp_ahead_ns = d->stamp_ns - wall_ns();
    } else if (r.message.topic == "camera.status") {
      auto st = proto::decode<proto::CameraStatus>(r.message.body);
      ASSERT_TRUE(st) << r.message.body;
      if (st->capture_age_ms) status = *st;
    }
  }
  ASSERT_TRUE(stamp_ahead_ns);
  EXPECT_NEAR(static_cast<double>(*stamp_ahead_ns) / 1e9, 3600.0, 1.0);
  ASSERT_TRUE(status) << p.err();
  EXPECT_EQ(status->test_stamp_offset_s, 3600.0);
  ASSERT_TRUE(status->capture_jitter_ms.has_value());
  EXPECT_GE(*status->capture_jitter_ms, 0.0);
  EXPECT_EQ(p.stop(), 0);
}

}  // namespace raf::camera
