// Another host's stamps in the referee's time: offsets of hours, a single
// frame from the future, a clock that steps forward or back for good, drift,
// and a backlog of genuinely old frames.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "raf/referee/stamp_mapper.hpp"

namespace {

using raf::referee::StampDecision;
using raf::referee::StampMapper;

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kS = 1'000'000'000;
constexpr std::int64_t kHour = 3600 * kS;
constexpr std::int64_t kPeriod = 33 * kMs;

// A camera at 30 Hz whose frames take 5-15 ms to arrive; the receiver's clock
// starts at 1000 s, the camera's stamps are `offset` away from it.
struct Stream {
  StampMapper mapper;
  std::mt19937 rng{7};
  std::int64_t recv_base = 1000 * kS;
  std::int64_t n = 0;

  std::int64_t capture_time(std::int64_t i) const { return recv_base + i * kPeriod; }
  std::int64_t latency() {
    return 5 * kMs + std::uniform_int_distribution<std::int64_t>(0, 10 * kMs)(rng);
  }
  // The next frame, stamped `stamp_offset` off the receiver's clock.
  std::pair<std::int64_t, StampDecision> next(std::int64_t stamp_offset) {
    const std::int64_t captured = capture_time(n++);
    const std::int64_t recv = captured + latency();
    return {captured, mapper.observe(recv, captured + stamp_offset)};
  }
};

TEST(StampMapper, AnHourOffMapsOntoTheReceiversTimeWithinTheLatencyJitter) {
  for (const std::int64_t offset : {kHour, -kHour, std::int64_t{0}}) {
    Stream s;
    for (int i = 0; i < 600; ++i) {
      auto [captured, d] = s.next(offset);
      ASSERT_EQ(d.verdict, StampDecision::Verdict::Accepted) << i;
      // The fastest path is taken as the transport time: mapped times are at
      // most the jitter (10 ms) after the capture, never after the receipt.
      EXPECT_GE(d.t_ns, captured) << i;
      EXPECT_LE(d.t_ns, captured + 15 * kMs) << i;
    }
    const auto& st = s.mapper.stats();
    EXPECT_EQ(st.dropped_future + st.dropped_stale + st.jumps, 0u);
    EXPECT_NEAR(static_cast<double>(st.offset_ns), static_cast<double>(-offset + 5 * kMs),
                2.0 * kMs);
    EXPECT_GT(st.jitter_ns, 0.5 * kMs);
    EXPECT_LT(st.jitter_ns, 10.0 * kMs);
  }
}

TEST(StampMapper, OneFrameStamped30sAheadIsDroppedAndMovesNothing) {
  for (const std::int64_t ahead : {30 * kS, std::int64_t{7'400'000'000} * kS}) {
    Stream s;
    for (int i = 0; i < 100; ++i) s.next(kHour);
    // The bad frame: held (it could be the first of a step), never a time.
    auto bad = s.next(kHour + ahead).second;
    EXPECT_EQ(bad.verdict, StampDecision::Verdict::Held);
    // The next good frame drops it.
    auto [captured, good] = s.next(kHour);
    EXPECT_EQ(good.verdict, StampDecision::Verdict::Accepted);
    EXPECT_EQ(good.drop_held, 1u);
    EXPECT_TRUE(good.release_held_t_ns.empty());
    EXPECT_LE(good.t_ns, captured + 15 * kMs);
    EXPECT_EQ(s.mapper.stats().dropped_future, 1u);
    EXPECT_EQ(s.mapper.stats().jumps, 0u);
  }
}

TEST(StampMapper, AFrameOlderThanTheBoundIsDropped) {
  Stream s;
  for (int i = 0; i < 100; ++i) s.next(0);
  // A frame stamped 5 s before its capture (a stale buffer, a wrong stamp).
  EXPECT_EQ(s.next(-5 * kS).second.verdict, StampDecision::Verdict::Held);
  auto [captured, good] = s.next(0);
  EXPECT_EQ(good.drop_held, 1u);
  EXPECT_EQ(s.mapper.stats().dropped_stale, 1u);
  EXPECT_LE(good.t_ns, captured + 15 * kMs);
}

TEST(StampMapper, AClockThatStepsForGoodIsFollowedAndNoFrameIsLost) {
  for (const std::int64_t step : {30 * kS, -30 * kS}) {
    Stream s;
    for (int i = 0; i < 100; ++i) s.next(kHour);
    std::vector<std::int64_t> held_captures;
    std::vector<std::int64_t> released;
    StampDecision confirmed;
    for (int i = 0; i < 20 && released.empty(); ++i) {
      auto [captured, d] = s.next(kHour + step);
      if (d.verdict == StampDecision::Verdict::Held) {
        held_captures.push_back(captured);
        continue;
      }
      confirmed = d;
      released = d.release_held_t_ns;
      held_captures.push_back(captured);  // this frame comes last
      released.push_back(d.t_ns);
    }
    ASSERT_TRUE(confirmed.jump_ns.has_value()) << step;
    EXPECT_NEAR(static_cast<double>(*confirmed.jump_ns), static_cast<double>(-step), 15.0 * kMs);
    EXPECT_EQ(confirmed.drop_held, 0u);
    ASSERT_EQ(released.size(), held_captures.size());
    // jump_samples (5) over at least 0.2 s: 8 frames at 30 Hz.
    EXPECT_EQ(released.size(), 8u);
    for (std::size_t i = 0; i < released.size(); ++i) {
      // Each held frame keeps its own time, as if the clock had never stepped.
      EXPECT_GE(released[i], held_captures[i] - 15 * kMs);
      EXPECT_LE(released[i], held_captures[i] + 15 * kMs);
    }
    // And the frames after it are ordinary.
    for (int i = 0; i < 50; ++i) {
      auto [captured, d] = s.next(kHour + step);
      ASSERT_EQ(d.verdict, StampDecision::Verdict::Accepted);
      EXPECT_NEAR(static_cast<double>(d.t_ns), static_cast<double>(captured), 15.0 * kMs);
    }
    const auto& st = s.mapper.stats();
    EXPECT_EQ(st.jumps, 1u);
    EXPECT_EQ(st.dropped_future + st.dropped_stale, 0u);
  }
}

TEST(StampMapper, DriftOfTheCameraClockIsFollowed) {
  // 200 ppm either way over ten minutes: 120 ms, far more than the jitter.
  for (const double ppm : {200.0, -200.0}) {
    Stream s;
    std::int64_t worst = 0;
    for (int i = 0; i < 18000; ++i) {
      const std::int64_t captured = s.capture_time(s.n);
      const auto drift = static_cast<std::int64_t>(static_cast<double>(i * kPeriod) * ppm * 1e-6);
      auto d = s.next(kHour + drift).second;
      ASSERT_EQ(d.verdict, StampDecision::Verdict::Accepted) << i;
      worst = std::max<std::int64_t>(worst, std::llabs(d.t_ns - captured));
    }
    // Within the window's drift (10 s at 200 ppm = 2 ms) plus the jitter.
    EXPECT_LT(worst, 20 * kMs) << ppm;
    EXPECT_EQ(s.mapper.stats().jumps, 0u);
  }
}

TEST(StampMapper, ABacklogOfOldFramesIsNotTakenForAStep) {
  Stream s;
  for (int i = 0; i < 100; ++i) s.next(0);
  // The receiver stalls for 3 s, then reads 90 queued frames within 90 ms.
  const std::int64_t resume = s.capture_time(s.n) + 3 * kS;
  int accepted = 0;
  for (int i = 0; i < 90; ++i) {
    const std::int64_t captured = s.capture_time(s.n++);
    auto d = s.mapper.observe(resume + i * kMs, captured);
    if (d.verdict == StampDecision::Verdict::Accepted) {
      ++accepted;
      EXPECT_LE(d.t_ns, captured + 15 * kMs);
    }
  }
  // The ones older than 2 s are dropped, the rest kept with their own times.
  EXPECT_GT(accepted, 20);
  EXPECT_EQ(s.mapper.stats().jumps, 0u);
  EXPECT_GT(s.mapper.stats().dropped_stale, 20u);
}

}  // namespace
