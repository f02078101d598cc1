// raf-clock's service driven in-process: its real sockets on loopback (the
// shipped config, patched to free ports by the harness), a ManualTime for its
// clock, and the test turning its loop one step at a time. Time passes only
// when the test says so: a 1.5 s spacing is checked at 1.4 s and at 1.6 s
// without waiting for either, and nothing sleeps.
#include <gtest/gtest.h>

#include <fstream>

#include "harness.hpp"
#include "raf/clock/service.hpp"
#include "raf/json_file.hpp"
#include "raf/proto/command.hpp"
#include "raf/time_source.hpp"
#include "raf/zmq_util.hpp"

using namespace clock_test;

namespace {

using namespace std::chrono_literals;
using raf::clock::ClockService;
using raf::proto::CommandReply;
using raf::proto::CommandRequest;
constexpr std::int64_t kMs = 1'000'000;

class InProcessClock : public ::testing::Test {
 protected:
  void SetUp() override {
    // Round 3's spacing shortened, so that both sides of it are cheap to reach.
    Json rules = raf::load_json_file(rig_.config() / "rules.json").value();
    rules["run_start_spacing_s"]["3"] = 1.5;
    std::ofstream(rig_.config() / "rules.json") << rules.dump();
    options_.config_dir = rig_.config();
    options_.journal = rig_.journal().string();
    options_.insecure = true;
    options_.time = &time_;
    auto service = ClockService::create(options_);
    ASSERT_TRUE(service) << service.error().message;
    service_ = std::move(*service);
    commands_ = raf::make_socket(ctx_, zmq::socket_type::dealer, raf::ZmqSettings{});
    commands_.connect(service_->command_endpoint());
  }

  // Sends one command and turns the service's loop until its reply is back.
  // Each turn waits on the service's sockets (up to 20 ms), never on a clock.
  CommandReply ask(const std::string& name, const Json& args = Json::object()) {
    CommandRequest request;
    request.seq = ++seq_;
    request.stamp_ns = time_.wall_ns();
    request.id = "t" + std::to_string(seq_);
    request.command = name;
    request.args = args;
    const auto body = raf::proto::encode(request);
    EXPECT_TRUE(commands_.send(zmq::buffer(body), zmq::send_flags::none));
    for (int turn = 0; turn < 100; ++turn) {
      service_->step(20ms);
      zmq::message_t msg;
      if (!commands_.recv(msg, zmq::recv_flags::dontwait)) continue;
      auto reply = raf::proto::decode<CommandReply>(msg.to_string());
      EXPECT_TRUE(reply) << reply.error().message;
      if (reply && reply->id == request.id) return *reply;
    }
    ADD_FAILURE() << name << ": no reply";
    return {};
  }

  Json ok(const std::string& name, const Json& args = Json::object()) {
    const auto reply = ask(name, args);
    EXPECT_FALSE(reply.error) << name << ": " << reply.error.value_or("");
    return reply.result;
  }

  TestRig rig_{"inproc"};
  raf::ManualTime time_;
  raf::clock::ServiceOptions options_;
  std::unique_ptr<ClockService> service_;
  zmq::context_t ctx_;
  zmq::socket_t commands_;
  std::uint64_t seq_ = 0;
};

TEST_F(InProcessClock, RunStartSpacingHoldsToTheServicesOwnTime) {
  ok("set_round", {{"round", 3}});
  ok("start_trial");
  EXPECT_EQ(ok("start_run")["run"], 1);
  ok("stop_run");
  time_.advance(1400 * kMs);
  const auto early = ask("start_run");
  ASSERT_TRUE(early.error);
  EXPECT_NE(early.error->find("needs 1.5 s"), std::string::npos) << *early.error;
  EXPECT_NEAR(ok("status")["next_run_start_wait_s"].get<double>(), 0.1, 1e-6);
  time_.advance(200 * kMs);
  EXPECT_EQ(ok("start_run")["run"], 2);
}

TEST_F(InProcessClock, TheTrialsTimeIsTheServicesTimeToTheNanosecond) {
  ok("start_trial");
  time_.advance(12'345 * kMs);
  const Json status = ok("status");
  EXPECT_DOUBLE_EQ(status["trial_elapsed_s"].get<double>(), 12.345);
  EXPECT_DOUBLE_EQ(status["trial_left_s"].get<double>(), 600 - 12.345);
  // The wall clock stepping (NTP, an operator) does not move the trial.
  time_.step_wall(3600'000 * kMs);
  EXPECT_DOUBLE_EQ(ok("status")["trial_left_s"].get<double>(), 600 - 12.345);
}

TEST_F(InProcessClock, ABadCommandIsRefusedAndChangesNothing) {
  ok("start_trial");
  const auto before = ok("status");
  const auto reply = ask("set_round", {{"round", 9}});
  ASSERT_TRUE(reply.error);
  const auto after = ok("status");
  EXPECT_EQ(after["round"], before["round"]);
  EXPECT_EQ(after["trial_id"], before["trial_id"]);
  EXPECT_EQ(after["run"], before["run"]);
}

}  // namespace
