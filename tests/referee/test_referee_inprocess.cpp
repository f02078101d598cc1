// The referee service driven in-process (inprocess_referee.hpp): its real
// sockets on inproc://, a ManualTime for its clock, and the test turning
// its loop one step at a time. Nothing sleeps.
#include <gtest/gtest.h>

#include <filesystem>

#include "inprocess_referee.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/replay.hpp"
#include "scenario.hpp"

namespace raf::referee {
namespace {

using namespace std::chrono_literals;
constexpr double kDelay = 2.0;
constexpr std::int64_t kMs = 1'000'000;

class InProcessReferee : public test::InProcessRefereeFixture {
 protected:
  InProcessReferee() : InProcessRefereeFixture("raf-referee-inproc", kDelay) {}

  void SetUp() override {
    detections_ = bind_input("detections");
    options_.detections_connect = "inproc://detections";
    open_referee({&detections_});
  }

  // One camera frame, received as it is captured.
  void send_frame(const proto::Detections& d) { send_detections(detections_, d); }

  zmq::socket_t detections_;
};

TEST_F(InProcessReferee, TheRound3RunScores8FromItsSocketsWithNoSleep) {
  const proto::ClockRun run = start_round3_run();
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
