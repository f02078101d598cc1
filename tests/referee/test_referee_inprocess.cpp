// The referee service driven in-process: its real sockets on inproc://, a
// ManualTime for its clock, and the test turning its loop one step at a
// time. Nothing sleeps: each step waits on a message or returns at once.
#include <gtest/gtest.h>

#include <filesystem>

#include "engine_env.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/referee.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/replay.hpp"
#include "raf/referee/service.hpp"
#include "raf/time_source.hpp"
#include "raf/zmq_util.hpp"
#include "scenario.hpp"
#include "temp_journal.hpp"

namespace raf::referee {
namespace {

using namespace std::chrono_literals;
constexpr double kDelay = 2.0;
constexpr std::int64_t kMs = 1'000'000;

class InProcessReferee : public ::testing::Test {
 protected:
  void SetUp() override {
    // The inputs' publishers are XPUBs: the test waits for the referee's
    // subscription instead of guessing how long it takes.
    detections_ = make_socket(zmq_, zmq::socket_type::xpub, ZmqSettings{});
    detections_.bind("inproc://detections");
    clock_ = make_socket(zmq_, zmq::socket_type::xpub, ZmqSettings{});
    clock_.bind("inproc://clock");
    options_.detections_connect = "inproc://detections";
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
    for (zmq::socket_t* pub : {&detections_, &clock_}) {
      pub->set(zmq::sockopt::rcvtimeo, 2000);
      zmq::message_t subscription;
      ASSERT_TRUE(pub->recv(subscription)) << "the referee never subscribed";
    }
  }

  // The clock's message at the referee's current time (its own time base
  // is the ManualTime's steady time here: one host).
  void send_clock(proto::ClockRun m) {
    m.seq = ++clock_seq_;
    m.mono_ns = time_.mono_ns();
    m.stamp_ns = time_.wall_ns();
    send_topic_message(clock_, proto::ClockRun::kTopic, proto::encode(m));
    service_->poll_once(100ms);
  }

  // One camera frame, received as it is captured.
  void send_frame(proto::Detections d) {
    send_topic_message(detections_, proto::Detections::kTopic, proto::encode(d));
    service_->poll_once(100ms);
  }

  // The latest referee.state published (waits for at least one).
  proto::RefereeState last_state() {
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
  test::TempJournal journal_{"raf-referee-inproc"};
  raf::test::EngineEnv env_{kDelay};
  ServiceOptions options_;
  zmq::socket_t detections_, clock_, states_;
  std::unique_ptr<RefereeService> service_;
  std::uint64_t clock_seq_ = 0;
};

TEST_F(InProcessReferee, TheRound3RunScores8FromItsSocketsWithNoSleep) {
  auto draw = parse_parts_spec(raf::test::kRound3Parts);
  ASSERT_TRUE(draw);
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
  ASSERT_TRUE(service_->state().run_active);

  // The camera's stamps are its own clock: an hour off the referee's.
  raf::test::Script script(time_.mono_ns() + 3600'000 * kMs, raf::test::kStartSlots);
  raf::test::round3_first_half(script, kDelay);
  raf::test::round3_second_half(script, kDelay);
  for (const auto& frame : script.frames()) {
    time_.advance(100 * kMs);  // the script's frame period
    send_frame(frame);
  }
  EXPECT_EQ(service_->state().score(), 8);
  EXPECT_EQ(service_->state().delivered(), 4);
  const auto published = last_state();
  EXPECT_EQ(published.score, 8);
  EXPECT_EQ(published.delivered, 4);
  // Run time is the referee's: the frames' span, not the camera's hour.
  EXPECT_NEAR(published.run_time_s, script.elapsed_s(), 0.25);

  proto::ClockRun stop = run;
  stop.event = "run_stopped";
  stop.run_time_s = published.run_time_s;
  send_clock(stop);
  EXPECT_FALSE(service_->state().run_active);
  ASSERT_TRUE(service_->state().last_run);
  EXPECT_EQ(service_->state().last_run->score, 8);

  // Journalled before it was published: a new referee resumes from it.
  service_.reset();
  auto journal = Journal::open(journal_.file);
  ASSERT_TRUE(journal) << journal.error().message;
  auto recovered = (*journal)->recover(env_.ctx());
  ASSERT_TRUE(recovered) << recovered.error().message;
  EXPECT_EQ(recovered->state.last_run->score, 8);
}

TEST_F(InProcessReferee, TimeMovesOnlyWithItsTimeSource) {
  auto draw = parse_parts_spec("40:B");
  ASSERT_TRUE(draw);
  proto::ClockRun run;
  run.event = "run_started";
  run.trial_id = 1;
  run.round = 1;
  run.run = 1;
  run.draw = *draw;
  send_clock(run);
  // A part on a machine input would wait kDelay; with no time passing the
  // referee's clock does not move however often its loop turns.
  const auto before = service_->state().now_ns;
  for (int i = 0; i < 20; ++i) service_->poll_once(0ms);
  EXPECT_EQ(service_->state().now_ns, before);
  time_.advance(1500 * kMs);
  proto::ClockRun tick = run;
  tick.event = "tick";
  tick.run_time_s = 1.5;
  send_clock(tick);
  EXPECT_EQ(service_->state().now_ns - before, 1500 * kMs);
}

}  // namespace
}  // namespace raf::referee
