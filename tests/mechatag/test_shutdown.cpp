// raf-mechatag as a process: SIGTERM while detect requests are queued and
// being served (the simulator camera renders each frame, slowly). Every
// request must get an answer (its result, or "the service is stopping") and
// the process must exit cleanly, promptly.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <iostream>
#include <set>
#include <thread>

#include "raf/mechatag/client.hpp"
#include "raf/test/ports.hpp"
#include "raf/test/process.hpp"
#include "raf/test/temp_dir.hpp"

namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

TEST(MechaTagShutdown, SigtermAnswersEveryRequestAndExits) {
  const std::string endpoint = raf::test::loopback(raf::test::free_port());
  const raf::test::TempDir dir("mechatag-shutdown");
  raf::test::Process service({raf::test::binary("services/mechatag/raf-mechatag"), "--config",
                              std::string(RAF_SOURCE_DIR) + "/config", "--bind", endpoint,
                              "--camera", "sim:PTNI", "--workers", "1"},
                             dir / "service.log");
  ASSERT_GT(service.pid(), 0);
  raf::mechatag::MechaTagClient client(endpoint, "shutdown-test");
  // Up and answering.
  {
    raf::proto::MechaTagRequest status;
    status.op = "status";
    auto r = client.call(status, 10s);
    ASSERT_TRUE(r.ok()) << r.error().message;
  }
  // Three detects: one being served (rendering), two queued.
  std::set<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    raf::proto::MechaTagRequest detect;
    detect.op = "detect";
    ids.insert(client.send(detect));
  }
  std::this_thread::sleep_for(100ms);
  const auto t0 = Clock::now();
  service.signal(SIGTERM);
  std::set<std::string> answered;
  while (answered.size() < ids.size()) {
    const auto reply = client.receive(3s);
    if (!reply) break;
    if (!ids.count(reply->request_id)) continue;
    answered.insert(reply->request_id);
    if (reply->status != "ok") {
      EXPECT_EQ(reply->status, "error");
      ASSERT_TRUE(reply->error.has_value());
      EXPECT_NE(reply->error->find("stopping"), std::string::npos) << *reply->error;
    }
  }
  const int code = service.wait(10s);
  const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  EXPECT_EQ(answered, ids) << "every request in flight is answered";
  EXPECT_EQ(code, 0) << service.log();
  // Measured, not asserted against the clock (the machine is shared): the
  // grace for a detection in progress is 0.5 s and rendering is cancelled.
  std::cout << "SIGTERM to exit: " << ms << " ms\n";
}

}  // namespace
