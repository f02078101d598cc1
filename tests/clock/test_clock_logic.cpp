// The clock library, table-driven: time left, draws per round (valid and
// reproducible from the seed), the run-start spacing, refused changes, and
// the recovery of time over a restart.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "raf/clock/clock.hpp"
#include "raf/clock/config.hpp"
#include "raf/clock/recovery.hpp"
#include "raf/json_file.hpp"

using namespace raf;
using namespace raf::clock;

namespace {

constexpr std::int64_t kS = 1'000'000'000;
constexpr std::int64_t kT0 = 5'000 * kS;  // an arbitrary monotonic start

ClockConfig shipped_rules(std::uint64_t seed = 7) {
  auto j = load_json_file(std::string(RAF_SOURCE_DIR) + "/config/rules.json");
  EXPECT_TRUE(j) << j.error().message;
  auto rules = parse_rules(*j);
  EXPECT_TRUE(rules) << rules.error().message;
  return ClockConfig{*rules, seed, ""};
}

// Applies a change that must succeed.
ClockState must(const Clock& clock, const ClockState& s, const Change& c, std::int64_t now) {
  auto out = clock.apply(s, c, now);
  EXPECT_FALSE(out.error) << change_name(c) << ": " << out.error.value_or("");
  return out.state;
}

ClockState trial_in_round(const Clock& clock, int round, std::int64_t now = kT0) {
  ClockState s = must(clock, ClockState{}, SetRound{round}, now);
  return must(clock, s, StartTrial{}, now);
}

ClockState trial_after_stop(const Clock& clock) {
  return must(clock, trial_in_round(clock, 1), StopTrial{}, kT0 + kS);
}

}  // namespace

TEST(ClockRules, StartTrialMayNameTheRoundAndTheTrialNumber) {
  const Clock clock(shipped_rules());
  ClockState s = must(clock, ClockState{}, StartTrial{3, 17}, kT0);
  EXPECT_EQ(s.round, 3);
  EXPECT_EQ(s.trial_id, 17);
  s = must(clock, s, StartRun{3}, kT0 + kS);
  EXPECT_EQ(s.run, 1);
  s = must(clock, s, StopTrial{}, kT0 + 2 * kS);
  s = must(clock, s, StartTrial{}, kT0 + 3 * kS);
  EXPECT_EQ(s.trial_id, 18);
  EXPECT_EQ(s.round, 3);
}

// The rules themselves are parsed and checked in tests/config/test_rules.cpp.

// services.json's clock section: wrong types and nonsense are refused by key
// (rate_hz 1e308 sent ~14k datagrams a second).
TEST(ClockConfig, BadServiceSettingsNameTheKey) {
  struct Case {
    Json patch;  // merged into "clock"
    std::string expected;
  };
  const std::vector<Case> cases = {
      {{{"broadcast", {{"rate_hz", 1e308}}}}, "clock.broadcast.rate_hz: must be 10..100"},
      {{{"broadcast", {{"rate_hz", "10"}}}}, "clock.broadcast.rate_hz: expected a number"},
      {{{"broadcast", {{"port", -1}}}}, "clock.broadcast.port: not a UDP port"},
      {{{"broadcast", {{"mode", "shout"}}}}, "clock.broadcast.mode: expected"},
      {{{"draw_seed", -1}}, "clock.draw_seed: expected an integer >= 0"},
      {{{"draw_seed", 1.5}}, "clock.draw_seed: expected an integer >= 0"},
      {{{"draw_seed", "7"}}, "clock.draw_seed: expected an integer >= 0"},
      {{{"journal", 5}}, "clock.journal: expected a string"},
  };
  auto base = load_json_file(std::string(RAF_SOURCE_DIR) + "/config/services.json");
  ASSERT_TRUE(base);
  ASSERT_TRUE(parse_services(*base));
  for (const auto& c : cases) {
    Json j = *base;
    j["clock"].merge_patch(c.patch);
    auto r = parse_services(j);
    ASSERT_FALSE(r) << c.patch.dump();
    EXPECT_NE(r.error().message.find(c.expected), std::string::npos) << r.error().message;
  }
}

TEST(ClockTime, TimeLeftAndRunTimeAlongATrial) {
  const Clock clock(shipped_rules());
  ClockState s = trial_in_round(clock, 1);
  struct Step {
    std::int64_t at_s;
    std::optional<Change> change;
    double trial_left_s;
    double run_time_s;
  };
  // Trial at t=0; run 1 from 10 s to 70 s; a repair until 100 s (the trial
  // clock keeps running), run 2 from 100 s.
  const std::vector<Step> steps = {
      {0, std::nullopt, 600, 0},    {5, std::nullopt, 595, 0},    {10, StartRun{}, 590, 0},
      {40, std::nullopt, 560, 30},  {70, StopRun{}, 530, 60},     {85, std::nullopt, 515, 60},
      {100, StartRun{}, 500, 0},    {130, std::nullopt, 470, 30}, {150, StopTrial{}, 450, 50},
      {400, std::nullopt, 450, 50},
  };
  for (const auto& st : steps) {
    const std::int64_t now = kT0 + st.at_s * kS;
    if (st.change) s = must(clock, s, *st.change, now);
    EXPECT_DOUBLE_EQ(clock.trial_left_s(s, now), st.trial_left_s) << "at " << st.at_s << " s";
    EXPECT_DOUBLE_EQ(clock.run_time_s(s, now), st.run_time_s) << "at " << st.at_s << " s";
  }
  EXPECT_EQ(s.run, 2);
}

TEST(ClockTime, TheTrialEndsAtItsExactEndWhenTheTickComesLate) {
  const Clock clock(shipped_rules());
  ClockState s = trial_in_round(clock, 1);
  s = must(clock, s, StartRun{}, kT0 + 100 * kS);
  auto early = clock.apply(s, Tick{}, kT0 + 599 * kS);
  EXPECT_FALSE(early.changed());
  auto late = clock.apply(s, Tick{}, kT0 + 612 * kS);  // the loop was 12 s late
  ASSERT_EQ(late.events.size(), 2u);
  EXPECT_EQ(late.events[0].kind, EventKind::RunStopped);
  EXPECT_EQ(late.events[1].kind, EventKind::TrialStopped);
  EXPECT_EQ(late.events[1].reason, "time_up");
  EXPECT_EQ(late.events[1].at_ns, kT0 + 600 * kS);
  EXPECT_TRUE(late.state.trial_expired);
  EXPECT_DOUBLE_EQ(clock.trial_left_s(late.state, kT0 + 700 * kS), 0);
  EXPECT_DOUBLE_EQ(clock.run_time_s(late.state, kT0 + 700 * kS), 500);
  auto again = clock.apply(late.state, StartRun{}, kT0 + 613 * kS);
  ASSERT_TRUE(again.error);
}

TEST(ClockRules, RefusedChangesSayWhyAndChangeNothing) {
  const Clock clock(shipped_rules());
  const ClockState idle{};
  ClockState trial = trial_in_round(clock, 2);
  ClockState running = must(clock, trial, StartRun{}, kT0 + kS);
  struct Case {
    std::string name;
    ClockState state;
    Change change;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"run without trial", idle, StartRun{}, "no trial is running: start_trial first"},
      {"stop run without run", trial, StopRun{}, "no run is running"},
      {"stop trial without trial", idle, StopTrial{}, "no trial is running"},
      {"second trial", trial, StartTrial{}, "trial 1 is running: stop_trial first"},
      {"second run", running, StartRun{}, "run 1 is running: stop_run first"},
      {"round during a trial", trial, SetRound{3}, "cannot change the round while trial 1"},
      {"round 4", idle, SetRound{4}, "round 4 does not exist (rounds 1..3)"},
      {"round 0", idle, SetRound{0}, "round 0 does not exist"},
      {"trial in round 5", idle, StartTrial{5, std::nullopt}, "round 5 does not exist"},
      {"trial id not after the last", trial_after_stop(clock), StartTrial{std::nullopt, 1},
       "trial_id 1 is not after the last trial (1)"},
      {"run in another round", trial, StartRun{3}, "trial 1 is in round 2, not 3"},
  };
  for (const auto& c : cases) {
    auto out = clock.apply(c.state, c.change, kT0 + 2 * kS);
    ASSERT_TRUE(out.error) << c.name;
    EXPECT_NE(out.error->find(c.expected), std::string::npos) << c.name << ": " << *out.error;
    EXPECT_TRUE(out.events.empty()) << c.name;
    EXPECT_EQ(state_to_json(out.state), state_to_json(c.state)) << c.name;
  }
  ClockState r3 = must(clock, idle, SetRound{3}, kT0);
  auto next = clock.apply(r3, NextRound{}, kT0);
  ASSERT_TRUE(next.error);
  EXPECT_NE(next.error->find("round 4 does not exist"), std::string::npos);
}

TEST(ClockRules, RunStartSpacingPerRound) {
  const Clock clock(shipped_rules());
  struct Case {
    int round;
    double second_start_after_s;  // after the first start (the run stopped at +5 s)
    bool allowed;
  };
  const std::vector<Case> cases = {
      {1, 6, true},  {1, 30, true},  {2, 6, false},   {2, 59.9, false},
      {2, 60, true}, {3, 30, false}, {3, 60.5, true},
  };
  for (const auto& c : cases) {
    ClockState s = trial_in_round(clock, c.round);
    s = must(clock, s, StartRun{}, kT0 + 10 * kS);
    s = must(clock, s, StopRun{}, kT0 + 15 * kS);
    const auto when = kT0 + 10 * kS + static_cast<std::int64_t>(c.second_start_after_s * 1e9);
    auto out = clock.apply(s, StartRun{}, when);
    EXPECT_EQ(!out.error, c.allowed) << "round " << c.round << " after " << c.second_start_after_s
                                     << " s: " << out.error.value_or("");
    if (!c.allowed) {
      EXPECT_NE(out.error->find("needs 60.0 s between run starts"), std::string::npos)
          << *out.error;
      EXPECT_NE(out.error->find("wait"), std::string::npos);
      EXPECT_EQ(out.state.run, 1);
    }
  }
}

TEST(ClockRules, ANewTrialResetsTheSpacingAndTheRunCounter) {
  const Clock clock(shipped_rules());
  ClockState s = trial_in_round(clock, 3);
  s = must(clock, s, StartRun{}, kT0 + kS);
  s = must(clock, s, StopTrial{}, kT0 + 2 * kS);
  s = must(clock, s, StartTrial{}, kT0 + 3 * kS);
  EXPECT_EQ(s.trial_id, 2);
  EXPECT_EQ(s.run, 0);
  s = must(clock, s, StartRun{}, kT0 + 4 * kS);  // 3 s after the last start, but a new trial
  EXPECT_EQ(s.run, 1);
}

TEST(ClockDraw, EveryRoundsDrawIsValidAndReproducibleFromTheSeed) {
  struct Case {
    int round;
    std::set<std::string> allowed;
    std::set<std::string> required;
  };
  const std::vector<Case> cases = {
      {1, {"B"}, {}}, {2, {"B", "G"}, {"G"}}, {3, {"B", "G", "R"}, {"R", "G"}}};
  const Clock a(shipped_rules(42));
  const Clock same(shipped_rules(42));
  const Clock other(shipped_rules(43));
  for (const auto& c : cases) {
    std::set<std::string> distinct;
    int differs_from_other_seed = 0;
    for (int run = 1; run <= 200; ++run) {
      auto d = a.draw(1, c.round, run);
      ASSERT_EQ(d.size(), 4u);
      std::string letters;
      std::set<std::string> seen;
      for (std::size_t i = 0; i < d.size(); ++i) {
        EXPECT_EQ(d[i].slot, static_cast<int>(i) + 1);
        EXPECT_EQ(d[i].id, 40 + static_cast<int>(i));
        EXPECT_TRUE(c.allowed.count(d[i].type)) << "round " << c.round << ": " << d[i].type;
        seen.insert(d[i].type);
        letters += d[i].type;
      }
      for (const auto& r : c.required)
        EXPECT_TRUE(seen.count(r)) << "round " << c.round << ": " << letters;
      auto again = same.draw(1, c.round, run);
      for (std::size_t i = 0; i < d.size(); ++i) EXPECT_EQ(again[i].type, d[i].type);
      auto o = other.draw(1, c.round, run);
      differs_from_other_seed += !std::equal(d.begin(), d.end(), o.begin(),
                                             [](auto& x, auto& y) { return x.type == y.type; });
      distinct.insert(letters);
    }
    if (c.round == 1) {
      EXPECT_EQ(distinct, std::set<std::string>{"BBBB"});
    } else {
      // 2^4-1 = 15 valid draws in round 2, 36 in round 3: 200 runs see many.
      EXPECT_GE(distinct.size(), c.round == 2 ? 12u : 25u) << "round " << c.round;
      EXPECT_GT(differs_from_other_seed, 100) << "round " << c.round;
    }
  }
}

TEST(ClockDraw, ARestartRedrawsAndTheDrawIsInTheState) {
  const Clock clock(shipped_rules(1));
  ClockState s = trial_in_round(clock, 3);
  std::set<std::string> draws;
  for (int i = 0; i < 8; ++i) {
    const std::int64_t t = kT0 + (1 + 61 * i) * kS;
    s = must(clock, s, StartRun{}, t);
    EXPECT_EQ(Clock::incoming_letters(s).size(), 4u);
    draws.insert(Clock::incoming_letters(s));
    s = must(clock, s, StopRun{}, t + kS);
  }
  EXPECT_GE(draws.size(), 3u);  // eight restarts, not the same draw every time
}

TEST(ClockDraw, AFixedDrawGivesEveryRunThoseTypesInSlotOrder) {
  ClockConfig cfg = shipped_rules(1);
  cfg.fixed_draw = "BGGR";
  const Clock clock(cfg);
  ClockState s = trial_in_round(clock, 3);
  for (int i = 0; i < 3; ++i) {
    const std::int64_t t = kT0 + (1 + 61 * i) * kS;
    s = must(clock, s, StartRun{}, t);
    EXPECT_EQ(Clock::incoming_letters(s), "BGGR");
    EXPECT_EQ(s.draw.at(3).id, 43);
    s = must(clock, s, StopRun{}, t + kS);
  }
}

TEST(ClockState, JsonRoundTrips) {
  const Clock clock(shipped_rules());
  ClockState s = trial_in_round(clock, 3);
  s = must(clock, s, StartRun{}, kT0 + 3 * kS);
  auto back = state_from_json(state_to_json(s));
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(state_to_json(*back), state_to_json(s));
  auto bad = state_from_json(Json{{"round", 1}});
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("clock state"), std::string::npos);
}

TEST(ClockRecovery, SameBootKeepsMonotonicTimeAndIgnoresAWallClockJump) {
  const Clock clock(shipped_rules());
  ClockState s = trial_in_round(clock, 1);
  s = must(clock, s, StartRun{}, kT0 + 20 * kS);
  const TimeAnchor saved{1'700'000'000 * kS, kT0 + 20 * kS, "boot-a"};
  // 30 s later on the monotonic clock; the wall clock was stepped back an hour.
  const TimeAnchor now{saved.wall_ns - 3600 * kS + 30 * kS, kT0 + 50 * kS, "boot-a"};
  auto r = recover(s, saved, now);
  EXPECT_TRUE(r.same_boot);
  EXPECT_EQ(r.downtime_ns, 30 * kS);
  EXPECT_NE(r.note.find("ignored"), std::string::npos) << r.note;
  EXPECT_DOUBLE_EQ(clock.run_time_s(r.state, now.mono_ns), 30);
  EXPECT_DOUBLE_EQ(clock.trial_left_s(r.state, now.mono_ns), 550);
}

TEST(ClockRecovery, NewBootUsesTheWallClockAndNeverGivesTimeBack) {
  const Clock clock(shipped_rules());
  ClockState s = trial_in_round(clock, 1);
  s = must(clock, s, StartRun{}, kT0 + 20 * kS);
  const TimeAnchor saved{1'700'000'000 * kS, kT0 + 20 * kS, "boot-a"};
  struct Case {
    std::int64_t wall_gap_s;
    double expect_run_time_s;
  };
  for (const Case& c : std::vector<Case>{{45, 45}, {0, 0}, {-120, 0}}) {
    const TimeAnchor now{saved.wall_ns + c.wall_gap_s * kS, 77 * kS, "boot-b"};
    auto r = recover(s, saved, now);
    EXPECT_FALSE(r.same_boot);
    EXPECT_DOUBLE_EQ(clock.run_time_s(r.state, now.mono_ns), c.expect_run_time_s)
        << "wall gap " << c.wall_gap_s << " s";
    if (c.wall_gap_s < 0) {
      EXPECT_NE(r.note.find("behind"), std::string::npos) << r.note;
    }
  }
}

namespace {

// The draw nobody can know in advance: each trial brings its own seed (the
// service reads it from the OS's random source), the draws follow it, and
// only a fixed seed (a rehearsal) gives the same draws to every trial.
TEST(ClockSeed, EachTrialDrawsFromItsOwnSeedAndAFixedSeedIsARehearsal) {
  ClockConfig random = shipped_rules(7);
  random.fixed_seed = false;
  const Clock clock(random);
  // Without a seed a trial is refused rather than drawn predictably.
  ClockState idle = must(clock, ClockState{}, SetRound{3}, kT0);
  EXPECT_TRUE(clock.apply(idle, StartTrial{}, kT0).error);
  std::vector<std::string> draws;
  for (std::uint64_t seed : {11ULL, 12ULL, 13ULL, 14ULL, 15ULL, 16ULL}) {
    StartTrial start;
    start.seed = seed;
    ClockState s = must(clock, idle, start, kT0);
    EXPECT_EQ(s.trial_seed, seed);
    EXPECT_FALSE(s.rehearsal);
    s = must(clock, s, StartRun{}, kT0 + kS);
    EXPECT_EQ(s.draw, clock.draw(seed, s.trial_id, 3, 1));
    draws.push_back(Clock::incoming_letters(s));
  }
  // Six seeds, one trial id: the draws are not all the same.
  EXPECT_GT(std::set<std::string>(draws.begin(), draws.end()).size(), 1u);

  const Clock rehearsal(shipped_rules(7));
  StartTrial ignored;
  ignored.seed = 99;
  ClockState r = must(rehearsal, idle, ignored, kT0);
  EXPECT_TRUE(r.rehearsal);
  EXPECT_EQ(r.trial_seed, 7u);
  // The seed survives the journal's round trip.
  auto back = state_from_json(state_to_json(r));
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->trial_seed, 7u);
  EXPECT_TRUE(back->rehearsal);
}

TEST(ClockTeams, ATrialsTeamMustBeListed) {
  ClockConfig cfg = shipped_rules(7);
  cfg.teams = Teams{{{"alpha", "Team Alpha"}}};
  const Clock clock(cfg);
  StartTrial unknown;
  unknown.team = "omega";
  auto refused = clock.apply(ClockState{}, unknown, kT0);
  ASSERT_TRUE(refused.error);
  EXPECT_NE(refused.error->find("unknown team 'omega' (teams.json: alpha)"), std::string::npos)
      << *refused.error;
  StartTrial known;
  known.team = "alpha";
  EXPECT_EQ(must(clock, ClockState{}, known, kT0).team, "alpha");
}

}  // namespace
