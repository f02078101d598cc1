// The service's `detect` op with an Aravis camera: arv-fake-gv-camera-0.8 on
// loopback. A frame is grabbed and detected (the fake camera's test pattern
// has no marker: "ok", not found, with a reason); when the camera process is
// killed the requests get error replies and the service goes on; a new
// camera process and detection resumes.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "raf/mechatag/client.hpp"
#include "raf/mechatag/server.hpp"
#include "raf/test/process.hpp"
#include "raf/test/temp_dir.hpp"

namespace {

using namespace raf;
using namespace std::chrono_literals;

const char* kFakeCamera = "/usr/bin/arv-fake-gv-camera-0.8";

// Aravis's own fake GigE Vision camera on loopback, killed with its handle.
std::unique_ptr<raf::test::Process> start_fake_camera(const raf::test::TempDir& dir) {
  return std::make_unique<raf::test::Process>(
      std::vector<std::string>{kFakeCamera, "-i", "127.0.0.1"}, dir / "fake.out", dir / "fake.err");
}

proto::MechaTagReply detect(mechatag::MechaTagClient& client) {
  proto::MechaTagRequest r;
  r.op = "detect";
  auto reply = client.call(r, 15s);
  EXPECT_TRUE(reply.ok()) << (reply.ok() ? "" : reply.error().message);
  return reply.ok() ? *reply : proto::MechaTagReply{};
}

// Detects until a reply has `status` (the camera needs a moment to listen,
// and to be noticed gone); the last reply.
proto::MechaTagReply detect_until(mechatag::MechaTagClient& client, const std::string& status,
                                  int attempts) {
  proto::MechaTagReply last;
  for (int i = 0; i < attempts; ++i) {
    last = detect(client);
    if (last.status == status) return last;
    std::this_thread::sleep_for(200ms);
  }
  return last;
}

TEST(MechaTagAravis, DetectFromFakeCameraSurvivesItsLoss) {
  if (!std::filesystem::exists(kFakeCamera)) GTEST_SKIP() << kFakeCamera << " not installed";
  const Json doc = *load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  auto grabber = mechatag::make_grabber("aravis:127.0.0.1", doc);
  if (!grabber) GTEST_SKIP() << grabber.error().message;
  mechatag::ServerOptions o;
  o.bind = "tcp://127.0.0.1:*";
  mechatag::MechaTagServer server(o, *mechatag::parse_mechatag_config(doc, "mechatag.json"),
                                  std::move(*grabber));
  ASSERT_TRUE(server.start().ok());
  mechatag::MechaTagClient client(server.endpoint(), "aravis-test");

  const raf::test::TempDir dir("mechatag-aravis");
  auto camera = start_fake_camera(dir);
  auto r = detect_until(client, "ok", 20);
  ASSERT_EQ(r.status, "ok") << r.error.value_or("");
  ASSERT_TRUE(r.result.has_value());
  if (!r.result->found) {
    ASSERT_TRUE(r.info.contains("failure"));
    EXPECT_FALSE(r.info["failure"].get<std::string>().empty());
    std::cout << "fake camera frame: not found: " << r.info["failure"] << "\n";
  }

  camera->stop(SIGKILL);
  r = detect_until(client, "error", 5);
  ASSERT_EQ(r.status, "error");
  ASSERT_TRUE(r.error.has_value());
  EXPECT_NE(r.error->find("aravis:127.0.0.1"), std::string::npos) << *r.error;
  std::cout << "camera gone: " << *r.error << "\n";
  proto::MechaTagRequest status;
  status.op = "status";
  EXPECT_EQ(client.call(status, 5s)->status, "ok");  // the service goes on

  camera = start_fake_camera(dir);
  r = detect_until(client, "ok", 20);
  EXPECT_EQ(r.status, "ok") << r.error.value_or("");
  server.stop();
}

}  // namespace
