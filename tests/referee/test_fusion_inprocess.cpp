// Two cameras into one referee, in-process (real sockets on inproc://, a
// ManualTime, no sleep): the round-3 run seen from two corners, parts hidden
// from one camera at a time, one camera knocked mid-run. The score is the
// single camera's, every part one camera sees is tracked, and the knocked
// camera is reported set aside from the state published after its frame.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>
#include <set>

#include "inprocess_referee.hpp"
#include "raf/referee/replay.hpp"
#include "scenario.hpp"

namespace raf::referee {
namespace {

using namespace std::chrono_literals;
constexpr double kDelay = 2.0;
constexpr std::int64_t kMs = 1'000'000;

class TwoCameraReferee : public test::InProcessRefereeFixture {
 protected:
  TwoCameraReferee() : InProcessRefereeFixture("raf-fusion-inproc", kDelay) {}

  void SetUp() override {
    for (const char* id : {"camA", "camB"}) {
      cameras_[id] = bind_input(id);
      options_.cameras_connect.push_back(std::string("inproc://") + id);
    }
    options_.detections_connect = "inproc://unused";
    open_referee({&cameras_["camA"], &cameras_["camB"]});
  }

  void send_frame(const proto::Detections& d) { send_detections(cameras_.at(d.camera_id), d); }

  std::map<std::string, zmq::socket_t> cameras_;
};

// One camera's view of a script frame: its id, its own noise and phase, the
// parts it cannot see left out, and a knock (its pose and its parts shifted).
proto::Detections view(proto::Detections d, const std::string& camera, std::int64_t phase_ns,
                       const std::set<int>& hidden, bool knocked, std::mt19937& rng) {
  std::normal_distribution<double> noise(0, 1.0);
  d.camera_id = camera;
  d.t_capture_ns += phase_ns;
  d.stamp_ns += phase_ns;
  proto::CameraPose pose;
  pose.position_mm = camera == "camA" ? std::array<double, 3>{-1100, -800, 1600}
                                      : std::array<double, 3>{1100, 800, 1600};
  if (knocked) pose.position_mm[0] += 150;
  pose.reprojection_error_px = 0.4;
  d.camera_pose = pose;
  std::vector<proto::PartObservation> seen;
  for (auto p : d.parts) {
    if (hidden.count(p.id)) continue;
    p.x_mm += noise(rng) + (knocked ? 80 : 0);
    p.y_mm += noise(rng);
    seen.push_back(p);
  }
  d.parts = seen;
  return d;
}

TEST_F(TwoCameraReferee, HiddenPartsStayTrackedAndAKnockedCameraLeavesTheScoreAt8) {
  start_round3_run();
  raf::test::Script script(time_.mono_ns() + 3600'000 * kMs, raf::test::kStartSlots);
  raf::test::round3_first_half(script, kDelay);
  raf::test::round3_second_half(script, kDelay);
  const auto& frames = script.frames();
  const std::size_t n = frames.size();
  std::mt19937 rng(11);
  int checked = 0, complete = 0;
  proto::RefereeState final_state;
  bool seen_set_aside = false, seen_back = false;
  for (std::size_t i = 0; i < n; ++i) {
    // The robot hides 41 from B over the first third, 42 and 43 from A over
    // the second; B is knocked for ten frames late in the run.
    std::set<int> hidden_a, hidden_b;
    if (i < n / 3) hidden_b = {41};
    if (i >= n / 3 && i < 2 * n / 3) hidden_a = {42, 43};
    const std::size_t knock = 5 * n / 6;
    const bool knocked = i >= knock && i < knock + 10;
    // Both capture at once (the script's frame): B's frames arrive 30 ms
    // after A's every time, which the referee cannot tell from a clock
    // offset, so its stamps are those of A's frame.
    time_.advance(70 * kMs);
    send_frame(view(frames[i], "camA", 0, hidden_a, false, rng));
    send_frame(view(frames[i], "camB", 0, hidden_b, knocked, rng));
    time_.advance(30 * kMs);
    const auto state = last_state();
    final_state = state;
    std::set<int> visible;
    for (const auto& p : frames[i].parts) {
      if (!hidden_a.count(p.id) || !hidden_b.count(p.id)) visible.insert(p.id);
    }
    bool all = true;
    for (const auto& part : state.parts) {
      const bool tracked = part.seen_by && !part.seen_by->empty() && part.cov_mm2;
      if (visible.count(part.id) && !tracked) all = false;
    }
    ++checked;
    complete += all ? 1 : 0;
    for (const auto& c : state.cameras) {
      if (c.camera_id != "camB") continue;
      if (i == knock) {
        EXPECT_EQ(c.fusion.value_or(""), "set_aside") << "at B's first knocked frame";
        EXPECT_NE(c.set_aside_reason.value_or("").find("pose jumped"), std::string::npos);
      }
      seen_set_aside = seen_set_aside || c.fusion == "set_aside";
      seen_back = seen_back || (seen_set_aside && c.fusion == "used");
    }
  }
  EXPECT_GE(static_cast<double>(complete) / checked, 0.999) << complete << " of " << checked;
  EXPECT_TRUE(seen_set_aside);
  EXPECT_TRUE(seen_back) << "B is taken back once it agrees again";
  EXPECT_EQ(service_->state().score(), 8);
  EXPECT_EQ(service_->state().delivered(), 4);
  EXPECT_EQ(final_state.score, 8);
  for (const auto& part : final_state.parts) {
    ASSERT_TRUE(part.vx_mm_s && part.cov_mm2) << part.id;
    // At rest at the end (they were carried at 600 mm/s; the script jitters +-3 mm a frame).
    EXPECT_LT(std::hypot(*part.vx_mm_s, *part.vy_mm_s), 120) << part.id;
    EXPECT_GT((*part.cov_mm2)[0], 0);
  }
}

}  // namespace
}  // namespace raf::referee
