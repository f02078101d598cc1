// The display datagram (whole state, under 1400 bytes even at its largest)
// and the display's logic: newest datagram wins, time extrapolates, "no
// signal" after 2 s, the text and terminal renderings.
#include <gtest/gtest.h>

#include <algorithm>

#include "raf/clock/display.hpp"
#include "raf/clock/display_state.hpp"
#include "raf/json_file.hpp"

using namespace raf;
using namespace raf::clock;

namespace {

constexpr std::int64_t kS = 1'000'000'000;

ClockConfig rules() {
  auto j = load_json_file(std::string(RAF_SOURCE_DIR) + "/config/rules.json");
  return ClockConfig{*parse_rules(*j), 0, ""};
}

proto::RefereeState referee_for(const ClockState& s, int n_parts) {
  proto::RefereeState r;
  r.trial_id = s.trial_id;
  r.run = s.run;
  r.score = 5;
  r.best_runs.push_back({s.round, 0, 7, 2, 100});
  for (int i = 0; i < n_parts; ++i) {
    proto::PartState p;
    p.id = 40 + i;
    p.color = "White";
    p.state = "OnProcess";
    p.arrival_s = 123456.789;
    r.parts.push_back(p);
  }
  return r;
}

}  // namespace

TEST(DisplayState, FromTheDrawUntilTheRefereeDescribesTheRun) {
  const Clock clock(rules());
  ClockState s = clock.apply(ClockState{}, SetRound{3}, 0).state;
  s = clock.apply(s, StartTrial{}, 0).state;
  s = clock.apply(s, StartRun{}, 4 * kS).state;
  auto d = make_display_state(clock, s, std::nullopt, 10 * kS);
  EXPECT_EQ(d.round, 3);
  EXPECT_EQ(d.run, 1);
  EXPECT_DOUBLE_EQ(d.trial_left_s, 590);
  EXPECT_DOUBLE_EQ(d.run_time_s, 6);
  EXPECT_EQ(d.incoming, Clock::incoming_letters(s));
  ASSERT_EQ(d.parts.size(), 4u);
  EXPECT_EQ(d.parts[0].state, "Unassigned");
  EXPECT_EQ(d.parts[0].color, color_of_type(Rules{}, s.draw[0].type));

  auto ref = referee_for(s, 4);
  d = make_display_state(clock, s, ref, 10 * kS);
  EXPECT_EQ(d.score, 5);
  EXPECT_EQ(d.best_score, 7);
  EXPECT_EQ(d.parts[0].state, "OnProcess");
  EXPECT_DOUBLE_EQ(*d.parts[0].arrival_s, 123456.8);

  ref.run = 2;  // the referee is somewhere else: not believed
  d = make_display_state(clock, s, ref, 10 * kS);
  EXPECT_EQ(d.score, 0);
  EXPECT_EQ(d.parts[0].state, "Unassigned");
}

TEST(DisplayState, TheLargestDatagramFitsAndDecodes) {
  const Clock clock(rules());
  ClockState s = clock.apply(ClockState{}, StartTrial{}, 0).state;
  s = clock.apply(s, StartRun{}, kS).state;
  s.run = 99999;
  auto ref = referee_for(s, 12);  // more parts than the datagram may carry
  auto d = make_display_state(clock, s, ref, 2 * kS);
  d.seq = 9007199254740993ULL;  // beyond 2^53: still exact as an integer
  d.stamp_ns = 9223372036854775807LL;
  d.score = -2147483647;
  d.best_score = 2147483647;
  EXPECT_EQ(d.parts.size(), 8u);
  auto bytes = encode_datagram(d);
  ASSERT_TRUE(bytes) << bytes.error().message;
  EXPECT_LT(bytes->size(), proto::kClockDatagramMaxBytes);
  auto back = proto::decode<proto::ClockState>(*bytes);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->parts.size(), 8u);

  proto::ClockState huge = d;
  huge.incoming = std::string(2000, 'B');
  auto refused = encode_datagram(huge);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("reaches the limit of 1400"), std::string::npos);
}

TEST(DisplayState, RunMessagesCarryTheDrawOnRunStart) {
  const Clock clock(rules());
  ClockState s = clock.apply(ClockState{}, StartTrial{}, 0).state;
  auto started = clock.apply(s, StartRun{}, 3 * kS);
  auto m = make_run_message(clock, started.state, started.events.at(0), 3 * kS);
  EXPECT_EQ(m.event, "run_started");
  EXPECT_EQ(m.run, 1);
  EXPECT_DOUBLE_EQ(m.trial_elapsed_s, 3);
  ASSERT_EQ(m.draw.size(), 4u);
  EXPECT_EQ(m.draw[3].id, 43);
  EXPECT_EQ(m.draw[3].slot, 4);
  m.seq = 1;
  auto bytes = proto::encode(m);
  EXPECT_TRUE(proto::decode<proto::ClockRun>(bytes)) << bytes;
  auto tick = make_run_message(clock, started.state, std::nullopt, 5 * kS);
  EXPECT_EQ(tick.event, "tick");
  EXPECT_EQ(tick.draw.size(), 4u);  // late joiners learn the draw from ticks
  auto stopped = clock.apply(started.state, StopRun{}, 6 * kS);
  EXPECT_TRUE(make_run_message(clock, stopped.state, std::nullopt, 7 * kS).draw.empty());
  EXPECT_TRUE(make_run_message(clock, stopped.state, stopped.events.at(0), 7 * kS).draw.empty());
  EXPECT_DOUBLE_EQ(tick.run_time_s, 2);
}

TEST(DisplayFilter, NewestWinsAndARestartedClockIsBelieved) {
  DatagramFilter f;
  auto dg = [](std::uint64_t seq, std::int64_t stamp) {
    proto::ClockState d;
    d.seq = seq;
    d.stamp_ns = stamp;
    return d;
  };
  EXPECT_TRUE(f.offer(dg(10, 100)));
  EXPECT_FALSE(f.offer(dg(9, 90)));   // late duplicate
  EXPECT_TRUE(f.offer(dg(13, 130)));  // 11 and 12 lost
  EXPECT_TRUE(f.offer(dg(1, 5000)));  // the clock restarted: seq from 1, newer stamp
  EXPECT_EQ(f.latest()->seq, 1u);
  EXPECT_EQ(f.missing(), 2u);
  EXPECT_EQ(f.stale(), 1u);
}

TEST(DisplayView, ExtrapolatesAndLosesTheSignalAfterTwoSeconds) {
  proto::ClockState d;
  d.trial_active = true;
  d.run_active = true;
  d.trial_left_s = 100;
  d.run_time_s = 20;
  struct Case {
    double age_s;
    bool signal;
    double left;
    double run;
  };
  for (const Case& c : std::vector<Case>{{0, true, 100, 20},
                                         {0.5, true, 99.5, 20.5},
                                         {1.9, true, 98.1, 21.9},
                                         {2.5, false, 98, 22}}) {
    auto v = make_view(d, c.age_s);
    EXPECT_EQ(v.signal, c.signal) << c.age_s;
    EXPECT_NEAR(v.trial_left_s, c.left, 1e-9) << c.age_s;
    EXPECT_NEAR(v.run_time_s, c.run, 1e-9) << c.age_s;
  }
  d.run_active = false;
  d.trial_active = false;
  EXPECT_DOUBLE_EQ(make_view(d, 1.0).trial_left_s, 100);
  EXPECT_FALSE(make_view(std::nullopt, 0).signal);
}

// A rehearsal (a fixed seed or draw) says so on every display.
TEST(DisplayRender, ARehearsalSaysSoOnTheScreenAndInThePlainLines) {
  proto::ClockState d;
  d.seq = 1;
  d.team = "alpha";
  d.rehearsal = true;
  const auto lines = render_plain(make_view(d, 0));
  EXPECT_NE(std::find(lines.begin(), lines.end(), "rehearsal: fixed draw, not an official trial"),
            lines.end());
  EXPECT_NE(std::find(lines.begin(), lines.end(), "team: alpha"), lines.end());
  const std::string screen = render_terminal(make_view(d, 0), false, 80);
  EXPECT_NE(screen.find("REHEARSAL"), std::string::npos) << screen;
  EXPECT_NE(screen.find("TEAM alpha"), std::string::npos) << screen;
  d.rehearsal = false;
  EXPECT_EQ(render_terminal(make_view(d, 0), false, 80).find("REHEARSAL"), std::string::npos);
}

TEST(DisplayRender, PlainLinesAndTheTerminalScreen) {
  proto::ClockState d;
  d.seq = 7;
  d.round = 3;
  d.run = 2;
  d.trial_active = d.run_active = true;
  d.trial_left_s = 504.6;
  d.run_time_s = 95.4;
  d.score = 5;
  d.incoming = "BGGR";
  d.parts = {{40, "White", "Done", 41.2}, {41, "Green", "OnField", std::nullopt}};
  auto v = make_view(d, 0);
  auto lines = render_plain(v);
  const std::vector<std::string> expected_start = {"signal: ok",
                                                   "seq: 7",
                                                   "round: 3",
                                                   "run: 2",
                                                   "trial_active: yes",
                                                   "run_active: yes",
                                                   "time_left_s: 504.6",
                                                   "time_left: 08:25",
                                                   "run_time_s: 95.4",
                                                   "score: 5",
                                                   "best_score: 0",
                                                   "incoming: BGGR",
                                                   "part 40: White Done 41.2",
                                                   "part 41: Green OnField -"};
  EXPECT_EQ(lines, expected_start);
  EXPECT_EQ(render_plain(make_view(d, 3))[0], "signal: no signal");

  const std::string screen = render_terminal(v, true);
  for (const char* s : {"ROUND 3", "RUN 2", "SCORE 5", "INCOMING BGGR", "\x1b[47;30m", "41.2 s"})
    EXPECT_NE(screen.find(s), std::string::npos) << s;
  EXPECT_NE(render_terminal(make_view(d, 3), false).find("NO SIGNAL"), std::string::npos);
  EXPECT_EQ(mm_ss(600), "10:00");
  EXPECT_EQ(mm_ss(0.2), "00:01");
  EXPECT_EQ(mm_ss(0), "00:00");
  auto big = big_text("10:00");
  ASSERT_EQ(big.size(), 5u);
  EXPECT_EQ(big[0].substr(0, 5), "  #  ");
}
