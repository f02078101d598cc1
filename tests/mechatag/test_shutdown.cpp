// raf-mechatag as a process: SIGTERM while detect requests are queued and
// being served (the simulator camera renders each frame, slowly). Every
// request must get an answer (its result, or "the service is stopping") and
// the process must exit cleanly, promptly.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <set>
#include <thread>

#include "raf/mechatag/client.hpp"

namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

pid_t spawn(std::vector<std::string> argv, const std::filesystem::path& log) {
  std::fflush(nullptr);  // unflushed output would be written again by the child
  const pid_t pid = fork();
  if (pid == 0) {
    std::freopen(log.c_str(), "w", stderr);
    std::freopen("/dev/null", "w", stdout);
    std::vector<char*> args;
    for (auto& a : argv) args.push_back(a.data());
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  return pid;
}

// The exit status, or -1 if still running after `timeout`.
int wait_exit(pid_t pid, std::chrono::milliseconds timeout) {
  const auto until = Clock::now() + timeout;
  do {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid)
      return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    std::this_thread::sleep_for(5ms);
  } while (Clock::now() < until);
  return -1;
}

TEST(MechaTagShutdown, SigtermAnswersEveryRequestAndExits) {
  const int port = 26000 + getpid() % 2000;
  const std::string endpoint = "tcp://127.0.0.1:" + std::to_string(port);
  const auto log = std::filesystem::temp_directory_path() /
                   ("mechatag_shutdown_" + std::to_string(getpid()) + ".log");
  const pid_t pid =
      spawn({std::string(RAF_BINARY_DIR) + "/services/mechatag/raf-mechatag", "--config",
             std::string(RAF_SOURCE_DIR) + "/config", "--bind",
             "tcp://127.0.0.1:" + std::to_string(port), "--camera", "sim:PTNI", "--workers", "1"},
            log);
  ASSERT_GT(pid, 0);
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
  kill(pid, SIGTERM);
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
  const int code = wait_exit(pid, 10s);
  const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  if (code < 0) kill(pid, SIGKILL), wait_exit(pid, 2s);
  EXPECT_EQ(answered, ids) << "every request in flight is answered";
  EXPECT_EQ(code, 0);
  // Measured, not asserted against the clock (the machine is shared): the
  // grace for a detection in progress is 0.5 s and rendering is cancelled.
  std::cout << "SIGTERM to exit: " << ms << " ms\n";
  std::filesystem::remove(log);
}

}  // namespace
