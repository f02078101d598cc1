// raf-mechatag as a process under a bounded flood of large requests: two
// clients sending 7.5 MB images as fast as the service takes them took it to
// 3.75 GB within seconds, and another client waited 15 s for an answer. The
// peak memory (VmHWM) must stay within a bound and the other client must be
// answered; and a request over the size limit is refused unread.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>
#include <zmq.hpp>

#include "raf/mechatag/client.hpp"
#include "raf/proto/mechatag.hpp"
#include "raf/test/ports.hpp"
#include "raf/test/process.hpp"
#include "raf/test/temp_dir.hpp"

namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

// VmHWM or VmRSS of a process, in MB.
double memory_mb(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind(field + ":", 0) == 0) return std::stod(line.substr(field.size() + 1)) / 1024.0;
  return -1;
}

// A gray8 detect_image request of about `bytes` bytes.
std::string big_request(int client, int n, int width, int height) {
  raf::proto::MechaTagRequest r;
  r.seq = static_cast<std::uint64_t>(n + 1);
  r.stamp_ns = 1;
  r.request_id = "flood-" + std::to_string(client) + "-" + std::to_string(n);
  r.op = "detect_image";
  raf::proto::ImagePayload image;
  image.encoding = "gray8";
  image.width = width;
  image.height = height;
  const std::size_t b64 = (static_cast<std::size_t>(width) * height + 2) / 3 * 4;
  image.data_b64.assign(b64, 'A');  // all zero pixels
  r.image = image;
  return raf::proto::encode(r);
}

TEST(MechaTagFlood, TwoClientsOfLargeRequestsKeepMemoryBoundedAndOthersAnswered) {
  const std::string endpoint = raf::test::loopback(raf::test::free_port());
  const raf::test::TempDir dir("mechatag-flood");
  raf::test::Process service(
      {raf::test::binary("services/mechatag/raf-mechatag"), "--config",
       std::string(RAF_SOURCE_DIR) + "/config", "--bind", endpoint, "--camera", "sim:PTNI"},
      dir / "service.log");
  const pid_t pid = service.pid();
  ASSERT_GT(pid, 0);
  raf::mechatag::MechaTagClient other(endpoint, "other-robot");
  raf::proto::MechaTagRequest status;
  status.op = "status";
  ASSERT_TRUE(other.call(status, 10s).ok());
  const double baseline_mb = memory_mb(pid, "VmRSS");

  // 2800 x 2000 gray8 in base64: 7.47 MB a request, under the 8 MiB limit.
  std::atomic<bool> stop{false};
  std::atomic<int> sent{0};
  std::vector<std::thread> flooders;
  for (int c = 0; c < 2; ++c) {
    flooders.emplace_back([&, c] {
      zmq::context_t ctx(1);
      zmq::socket_t s(ctx, zmq::socket_type::dealer);
      s.set(zmq::sockopt::linger, 0);
      s.set(zmq::sockopt::sndtimeo, 100);
      s.connect(endpoint);
      const std::string body = big_request(c, 0, 2800, 2000);
      for (int n = 0; n < 400 && !stop; ++n) {
        if (s.send(zmq::buffer(body), zmq::send_flags::none)) ++sent;
        zmq::message_t reply;
        while (s.recv(reply, zmq::recv_flags::dontwait)) {
        }
      }
    });
  }
  // The other robot asks for the status 10 times while the flood runs; each
  // must be answered (the slowest is printed, not asserted: the machine is
  // shared, and it was 15 s before).
  int asked = 0, answered = 0;
  double worst_s = 0;
  for (int i = 0; i < 10; ++i) {
    std::this_thread::sleep_for(300ms);
    ++asked;
    const auto t = Clock::now();
    if (other.call(status, 10s).ok()) ++answered;
    worst_s = std::max(worst_s, std::chrono::duration<double>(Clock::now() - t).count());
  }
  const double peak_mb = memory_mb(pid, "VmHWM");
  stop = true;
  for (auto& t : flooders) t.join();
  std::printf(
      "flood: %d requests of 7.5 MB sent; RSS %.0f MB before, peak %.0f MB; "
      "other client %d/%d answered, slowest %.2f s\n",
      sent.load(), baseline_mb, peak_mb, answered, asked, worst_s);
  EXPECT_GT(sent.load(), 10) << "the flood did not flood";
  // The queue's budget is 64 MB and each client may hold 2 requests in
  // ZeroMQ's queue; decoding takes a few copies of one image per worker.
  EXPECT_LT(peak_mb - baseline_mb, 500.0);
  EXPECT_EQ(answered, asked);

  // Over the limit (8 MiB): refused without being parsed, the service goes on.
  raf::mechatag::MechaTagClient big(endpoint, "too-big");
  big.send_raw(big_request(9, 0, 4000, 2400));  // 12.8 MB
  auto refused = big.receive(10s);
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, "error");
  EXPECT_NE(refused->error.value_or("").find("oversized"), std::string::npos)
      << refused->error.value_or("");
  EXPECT_TRUE(other.call(status, 5s).ok());

  EXPECT_EQ(service.stop(SIGTERM, 10s), 0) << service.log();
}

}  // namespace
