// The referee service driven in-process, shared by its tests: its real
// sockets on inproc://, a ManualTime for its clock, and the test turning
// its loop one step at a time. Nothing sleeps: each step waits on a message
// or returns at once. The inputs' publishers are XPUBs, so the fixture
// waits for the referee's subscriptions instead of guessing how long they
// take.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "engine_env.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/detections.hpp"
#include "raf/proto/referee.hpp"
#include "raf/referee/replay.hpp"
#include "raf/referee/service.hpp"
#include "raf/time_source.hpp"
#include "raf/zmq_util.hpp"
#include "scenario.hpp"
#include "temp_journal.hpp"

namespace raf::referee::test {

class InProcessRefereeFixture : public ::testing::Test {
 protected:
  InProcessRefereeFixture(const std::string& journal_prefix, double machine_delay_s)
      : journal_(journal_prefix), env_(machine_delay_s) {}

  // A publisher of the referee's input bound at inproc://NAME.
  zmq::socket_t bind_input(const std::string& name) {
    auto pub = make_socket(zmq_, zmq::socket_type::xpub, ZmqSettings{});
    pub.bind("inproc://" + name);
    return pub;
  }

  // Opens the referee on options_ (its clock, publication and commands on
  // inproc:// here), subscribes to its states and waits until it has
  // subscribed to the clock and to every one of `inputs`.
  void open_referee(const std::vector<zmq::socket_t*>& inputs) {
    clock_ = bind_input("clock");
    options_.clock_connect = "inproc://clock";
    options_.pub_bind = "inproc://referee";
    options_.cmd_bind = "inproc://referee-cmd";
    options_.journal = journal_.file;
    auto service = RefereeService::open(options_, env_.field, env_.rules, zmq_, time_);
    ASSERT_TRUE(service) << service.error().message;
    service_ = std::move(*service);
    states_ = make_socket(zmq_, zmq::socket_type::sub, ZmqSettings{});
    states_.set(zmq::sockopt::subscribe, proto::RefereeState::kTopic);
    states_.set(zmq::sockopt::rcvtimeo, 2000);
    states_.connect("inproc://referee");
    std::vector<zmq::socket_t*> pubs = inputs;
    pubs.push_back(&clock_);
    for (zmq::socket_t* pub : pubs) {
      pub->set(zmq::sockopt::rcvtimeo, 2000);
      zmq::message_t subscription;
      ASSERT_TRUE(pub->recv(subscription)) << "the referee never subscribed";
    }
  }

  // The clock's message at the referee's current time (its own time base
  // is the ManualTime's steady time here: one host).
  void send_clock(proto::ClockRun m) {
    using namespace std::chrono_literals;
    m.seq = ++clock_seq_;
    m.mono_ns = time_.mono_ns();
    m.stamp_ns = time_.wall_ns();
    send_topic_message(clock_, proto::ClockRun::kTopic, proto::encode(m));
    service_->poll_once(100ms);
  }

  // One camera frame on its publisher, received as it is captured.
  void send_detections(zmq::socket_t& pub, const proto::Detections& d) {
    using namespace std::chrono_literals;
    send_topic_message(pub, proto::Detections::kTopic, proto::encode(d));
    service_->poll_once(100ms);
  }

  // Trial 1 and its run 1 of round 3 with the four parts of the paper's
  // round-3 run, started by the clock; returns the run's message.
  proto::ClockRun start_round3_run() {
    auto draw = parse_parts_spec(raf::test::kRound3Parts);
    EXPECT_TRUE(draw);
    if (!draw) return {};
    proto::ClockRun trial;
    trial.event = "trial_started";
    trial.trial_id = 1;
    trial.round = 3;
    send_clock(trial);
    proto::ClockRun run = trial;
    run.event = "run_started";
    run.run = 1;
    run.draw = *draw;
    send_clock(run);
    EXPECT_TRUE(service_->state().run_active);
    return run;
  }

  // The latest referee.state published (waits for at least one).
  proto::RefereeState last_state() {
    using namespace std::chrono_literals;
    std::optional<proto::RefereeState> last;
    for (;;) {
      auto got = recv_topic_message(states_, last ? 0ms : 2000ms);
      if (got.status != RecvStatus::Ok) break;
      auto s = proto::decode<proto::RefereeState>(got.message.body);
      if (s) last = *s;
    }
    EXPECT_TRUE(last) << "no referee.state";
    return last.value_or(proto::RefereeState{});
  }

  zmq::context_t zmq_;
  ManualTime time_;
  TempJournal journal_;
  raf::test::EngineEnv env_;
  ServiceOptions options_;
  zmq::socket_t clock_, states_;
  std::unique_ptr<RefereeService> service_;
  std::uint64_t clock_seq_ = 0;
};

}  // namespace raf::referee::test
