// The rules engine alone, table-driven: scripted runs in, score and part
// states out; and the lifecycle, manual scores and JSON round trips.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <set>

#include "engine_env.hpp"
#include "raf/json_file.hpp"
#include "raf/referee/engine.hpp"
#include "raf/referee/replay.hpp"
#include "raf/runtime.hpp"
#include "scenario.hpp"

namespace {

using namespace raf;
using namespace raf::referee;
using raf::test::Script;

constexpr std::int64_t kT0 = 1'765'678'000'000'000'000;
constexpr double kDelay = 2.0;

const raf::test::EngineEnv& env() {
  static const raf::test::EngineEnv e(kDelay);
  return e;
}

struct Outcome {
  State state;
  std::vector<proto::RefereeEvent> events;
};

Outcome run_script(int round, const std::string& parts, const std::function<void(Script&)>& fn) {
  Script s(kT0, raf::test::kStartSlots);
  fn(s);
  auto draw = parse_parts_spec(parts);
  if (!draw) throw std::runtime_error(draw.error().message);
  auto r = replay(s.jsonl(), round, *draw, env().ctx());
  return {r.state, r.events};
}

struct PartExpect {
  int id;
  std::string type;
  PartStatus status;
  int points;
};

struct Case {
  std::string name;
  int round;
  std::string parts;
  std::function<void(Script&)> script;
  int score;
  int delivered;
  std::vector<PartExpect> expect;
};

class ScriptedRuns : public ::testing::TestWithParam<Case> {};

TEST_P(ScriptedRuns, ScoreAndPartStates) {
  const auto& c = GetParam();
  auto out = run_script(c.round, c.parts, c.script);
  EXPECT_EQ(out.state.score(), c.score);
  EXPECT_EQ(out.state.delivered(), c.delivered);
  for (const auto& e : c.expect) {
    const auto* p = out.state.part(e.id);
    ASSERT_NE(p, nullptr) << e.id;
    EXPECT_EQ(p->type, e.type) << "part " << e.id;
    EXPECT_EQ(to_string(p->status), std::string(to_string(e.status))) << "part " << e.id;
    EXPECT_EQ(p->points, e.points) << "part " << e.id;
    EXPECT_EQ(p->arrival_s.has_value(), e.status == PartStatus::Done) << "part " << e.id;
  }
}

const std::vector<Case> kCases = {
    {"round3_full_is_8",
     3,
     raf::test::kRound3Parts,
     [](Script& s) {
       raf::test::round3_first_half(s, kDelay);
       raf::test::round3_second_half(s, kDelay);
     },
     8,
     4,
     {{40, "B", PartStatus::Done, 1},
      {41, "B", PartStatus::Done, 2},
      {42, "B", PartStatus::Done, 2},
      {43, "B", PartStatus::Done, 3}}},
    {"round3_first_half_is_3",
     3,
     raf::test::kRound3Parts,
     [](Script& s) { raf::test::round3_first_half(s, kDelay); },
     3,
     1,
     {{40, "B", PartStatus::Done, 1},
      {41, "B", PartStatus::OnField, 1},
      {42, "G", PartStatus::OnField, 0},
      {43, "G", PartStatus::OnField, 1}}},
    {"round1_blue_at_machine_scores_0",
     1,
     "40:B,41:B,42:B,43:B",
     [](Script& s) { s.move(40, "A1_in").hold(2).move(41, "B2_in").hold(2); },
     0,
     0,
     {{40, "B", PartStatus::OnField, 0}, {41, "B", PartStatus::OnField, 0}}},
    {"green_in_outgoing_scores_0",
     2,
     "40:B,41:G,42:B,43:B",
     [](Script& s) { s.move(41, "out2").hold(2); },
     0,
     0,
     {{41, "G", PartStatus::OnField, 0}}},
    {"red_at_machine_B_scores_0",
     3,
     raf::test::kRound3Parts,
     [](Script& s) { s.move(43, "B1_in").hold(2 + kDelay); },
     0,
     0,
     {{43, "R", PartStatus::OnField, 0}}},
    {"carried_through_outgoing_scores_0",
     1,
     "40:B,41:B,42:B,43:B",
     [](Script& s) {
       s.move_to(40, raf::test::place("west"), 600).hold(0.3);
       s.move_to(40, raf::test::place("east"), 300);  // through out1..out4 without stopping
       s.hold(2);
     },
     0,
     0,
     {{40, "B", PartStatus::OnField, 0}}},
    {"stopping_shorter_than_dwell_scores_0",
     1,
     "40:B,41:B,42:B,43:B",
     [](Script& s) { s.move(40, "out1").hold(0.6).move(40, "field").hold(2); },
     0,
     0,
     {{40, "B", PartStatus::OnField, 0}}},
    {"repeated_placement_scores_once",
     2,
     "40:G,41:B,42:B,43:B",
     [](Script& s) {
       s.move(40, "B1_in").hold(1.2).move(40, "field").hold(0.5).move(40, "B1_in").hold(1.5);
     },
     1,
     0,
     {{40, "G", PartStatus::OnProcess, 1}}},
    {"taken_off_before_the_delay_is_not_processed",
     2,
     "40:G,41:B,42:B,43:B",
     [](Script& s) { s.move(40, "B1_in").hold(1.2).move(40, "field").hold(kDelay + 1); },
     1,
     0,
     {{40, "G", PartStatus::OnField, 1}}},
    {"parts_not_in_the_draw_are_ignored",
     1,
     "40:B",
     [](Script& s) { s.move(41, "out1").hold(2); },
     0,
     0,
     {{40, "B", PartStatus::OnField, 0}}},
};

INSTANTIATE_TEST_SUITE_P(Table, ScriptedRuns, ::testing::ValuesIn(kCases),
                         [](const auto& info) { return info.param.name; });

TEST(Engine, RedBecomesGreenOnlyAfterTheDelay) {
  auto out = run_script(3, raf::test::kRound3Parts,
                        [](Script& s) { s.move(43, "A1_in").hold(1.5 + kDelay * 0.5); });
  EXPECT_EQ(out.state.part(43)->status, PartStatus::OnProcess);
  EXPECT_EQ(out.state.part(43)->type, "R");
  auto later = run_script(3, raf::test::kRound3Parts,
                          [](Script& s) { s.move(43, "A1_in").hold(1.5 + kDelay + 0.3); });
  EXPECT_EQ(later.state.part(43)->type, "G");
  EXPECT_EQ(later.state.part(43)->status, PartStatus::OnField);
}

TEST(Engine, EventsOfTheFullRound3RunSumTo8AndArrivalsIncrease) {
  auto out = run_script(3, raf::test::kRound3Parts, [](Script& s) {
    raf::test::round3_first_half(s, kDelay);
    raf::test::round3_second_half(s, kDelay);
  });
  int points = 0, delivered = 0;
  for (const auto& e : out.events) {
    if (e.type == "placement" || e.type == "delivered") points += e.points;
    delivered += e.type == "delivered";
  }
  EXPECT_EQ(points, 8);
  EXPECT_EQ(delivered, 4);
  EXPECT_LT(*out.state.part(40)->arrival_s, *out.state.part(41)->arrival_s);
  EXPECT_LT(*out.state.part(42)->arrival_s, *out.state.part(43)->arrival_s);
  ASSERT_EQ(out.state.best_runs.size(), 1u);
  EXPECT_EQ(out.state.best_runs[0].score, 8);
  EXPECT_EQ(out.state.best_runs[0].delivered, 4);
}

State started(int round, const std::string& parts, std::int64_t t = kT0) {
  State s;
  s = apply(s, {"test", TrialStarted{t, 7, round}}, env().ctx()).state;
  auto draw = parse_parts_spec(parts);
  return apply(s, {"test", RunStarted{t, 7, round, 1, *draw}}, env().ctx()).state;
}

TEST(Engine, ManualScoreNeedsAReasonAndOnlyPlusOrMinusOne) {
  auto s = started(1, "40:B");
  struct Row {
    int delta;
    std::string reason;
    bool accepted;
  };
  const std::vector<Row> rows = {{1, "robot pushed by hand", true},
                                 {-1, "", false},
                                 {2, "too much", false},
                                 {0, "nothing", false},
                                 {-1, "correction", true}};
  int expected = 0;
  for (const auto& row : rows) {
    auto a = apply(s, {"operator", ManualScore{kT0 + 1, row.delta, row.reason, "op"}}, env().ctx());
    EXPECT_EQ(!a.rejected.has_value(), row.accepted) << row.delta << " " << row.reason;
    if (row.accepted) {
      expected += row.delta;
      ASSERT_EQ(a.events.size(), 1u);
      EXPECT_EQ(a.events[0].type(), EventType::ManualScore);
      EXPECT_EQ(a.events[0].reason.value_or(""), row.reason);
    } else {
      EXPECT_FALSE(a.changed);
    }
    s = a.state;
    EXPECT_EQ(s.score(), expected);
  }
}

TEST(Engine, BestRunPerRoundAndTieBreak) {
  RunRecord a{1, "", 2, 1, 5, 1, 90, 0, 0}, b{1, "", 2, 2, 5, 2, 120, 0, 0},
      c{1, "", 2, 3, 5, 2, 100, 0, 0};
  const auto shipped = Rules{}.tie_break;  // more parts delivered, then the shorter time
  EXPECT_TRUE(better_run(b, a, shipped));  // more delivered wins over time
  EXPECT_TRUE(better_run(c, b, shipped));  // same delivered: shorter time
  EXPECT_FALSE(better_run(a, c, shipped));
  // The rules' tie-break is data: time first turns the order of b and a.
  const std::vector<TieBreak> time_first{TieBreak::TimeAsc, TieBreak::DeliveredPartsDesc};
  EXPECT_TRUE(better_run(a, b, time_first));
  EXPECT_FALSE(better_run(b, a, time_first));
  EXPECT_FALSE(better_run(a, a, time_first));  // equal runs: neither is better

  auto s = started(2, "40:B,41:G");
  s = apply(s, {"op", ManualScore{kT0 + 1, 1, "r", "op"}}, env().ctx()).state;
  s = apply(s, {"clock", RunStopped{kT0 + 10'000'000'000}}, env().ctx()).state;
  auto draw = *parse_parts_spec("40:B,41:G");
  s = apply(s, {"clock", RunStarted{kT0 + 80'000'000'000, 7, 2, 2, draw}}, env().ctx()).state;
  s = apply(s, {"clock", RunStopped{kT0 + 90'000'000'000}}, env().ctx()).state;
  ASSERT_EQ(s.best_runs.size(), 1u);
  EXPECT_EQ(s.best_runs[0].run, 1);  // run 1 scored 1, run 2 scored 0
  EXPECT_EQ(s.best_runs[0].score, 1);
  EXPECT_FALSE(s.run_active);
}

TEST(Engine, RunStartSpacingIsRecorded) {
  auto s = started(2, "40:B");
  auto draw = *parse_parts_spec("40:B");
  auto quick = apply(s, {"clock", RunStarted{kT0 + 30'000'000'000, 7, 2, 2, draw}}, env().ctx());
  ASSERT_FALSE(quick.rejected);
  bool found = false;
  for (const auto& e : quick.events) {
    const auto* started = std::get_if<raf::referee::event::RunStarted>(&e.detail);
    if (!started) continue;
    found = true;
    EXPECT_EQ(started->spacing_ok, false);
    EXPECT_NEAR(started->since_last_start_s.value_or(-1), 30.0, 1e-6);
    EXPECT_EQ(detail_json(e).at("spacing_ok"), false);  // and so on the wire
  }
  EXPECT_TRUE(found);
  auto spaced = apply(s, {"clock", RunStarted{kT0 + 61'000'000'000, 7, 2, 2, draw}}, env().ctx());
  const auto& last = spaced.events.back().detail;
  ASSERT_TRUE(std::holds_alternative<raf::referee::event::RunStarted>(last));
  EXPECT_EQ(std::get<raf::referee::event::RunStarted>(last).spacing_ok, true);
}

TEST(Engine, LifecycleRejectsWhatMakesNoSense) {
  State s;
  auto ctx = env().ctx();
  EXPECT_TRUE(apply(s, {"op", RunStopped{kT0}}, ctx).rejected);
  EXPECT_TRUE(apply(s, {"op", TrialStopped{kT0}}, ctx).rejected);
  EXPECT_TRUE(apply(s, {"op", RunStarted{kT0, 0, 1, 0, {}}}, ctx).rejected);  // no draw
  EXPECT_TRUE(apply(s, {"op", RunStarted{kT0, 0, 1, 0, {{1, 40, "X"}}}}, ctx).rejected);
  EXPECT_TRUE(apply(s, {"op", RoundSet{kT0, 4}}, ctx).rejected);
  EXPECT_TRUE(apply(s, {"op", ManualScore{kT0, 1, "no run", "op"}}, ctx).rejected);
  auto run = started(1, "40:B");
  auto again = apply(run, {"clock", RunStarted{kT0 + 5, 7, 1, 1, *parse_parts_spec("40:B")}}, ctx);
  EXPECT_TRUE(again.rejected);  // the clock repeating its announcement changes nothing
  EXPECT_TRUE(apply(run, {"op", RoundSet{kT0, 2}}, ctx).rejected);  // not during a run
  // Detections between runs change nothing.
  State idle;
  DetectionsFrame f{kT0, {{40, 245, -535}}, {}};
  EXPECT_FALSE(apply(idle, {"camera", f}, ctx).changed);
}

TEST(Engine, ResetRunClearsPartsAndScore) {
  auto out = run_script(1, "40:B,41:B", [](Script& s) { s.move(40, "out1").hold(1.5); });
  ASSERT_EQ(out.state.score(), 1);
  auto s = out.state;
  s.run_active = true;  // the replay stopped it; reset is for a running run
  auto r = apply(s, {"op", ResetRun{s.now_ns + 1, "op"}}, env().ctx());
  ASSERT_FALSE(r.rejected);
  EXPECT_EQ(r.state.score(), 0);
  EXPECT_EQ(r.state.part(40)->status, PartStatus::Unassigned);
}

TEST(Engine, AnEventSaysWhichFrameCausedIt) {
  auto s = started(1, "40:B");
  DetectionsFrame f{kT0 + 1'000'000'000, {{40, 0, 0}}, {}, "cam1", 77};
  auto a = apply(s, {"camera", f}, env().ctx());
  ASSERT_EQ(a.events.size(), 1u);
  const auto& seen = a.events[0];
  EXPECT_EQ(seen.type(), EventType::PartSeen);
  ASSERT_TRUE(seen.frame);
  EXPECT_EQ(*seen.frame, (proto::FrameRef{"cam1", 77}));
  const auto wire = to_proto(seen);
  EXPECT_EQ(wire.type, "part_seen");
  EXPECT_EQ(wire.detail, (Json{{"camera_id", "cam1"}, {"frame", 77}}));
  // A command's event has no frame.
  auto r = apply(a.state, {"op", ResetRun{a.state.now_ns + 1, "op"}}, env().ctx());
  ASSERT_EQ(r.events.size(), 1u);
  EXPECT_FALSE(r.events[0].frame);
  EXPECT_EQ(to_proto(r.events[0]).detail, (Json{{"by", "op"}}));
}

TEST(Engine, TimeNeverGoesBack) {
  auto s = started(1, "40:B");
  auto a =
      apply(s, {"camera", DetectionsFrame{kT0 + 5'000'000'000, {{40, 0, 0}}, {}}}, env().ctx());
  auto b = apply(a.state, {"camera", DetectionsFrame{kT0 + 1'000'000'000, {{40, 0, 0}}, {}}},
                 env().ctx());
  EXPECT_EQ(b.state.now_ns, kT0 + 5'000'000'000);
}

TEST(EngineJson, ChangesAndStateRoundTrip) {
  const std::vector<ChangeBody> bodies = {DetectionsFrame{kT0, {{40, 1.5, -2.5}}, 0.4},
                                          TrialStarted{kT0, 3, 2},
                                          TrialStopped{kT0},
                                          RunStarted{kT0, 3, 2, 4, *parse_parts_spec("40:B,41:G")},
                                          RunStopped{kT0},
                                          RoundSet{kT0, 3},
                                          ManualScore{kT0, -1, "why", "op"},
                                          ResetRun{kT0, "op"},
                                          Tick{kT0}};
  for (const auto& body : bodies) {
    Change c{"test", body};
    auto back = change_from_json(Json::parse(change_to_json(c).dump()));
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->origin, "test");
    EXPECT_TRUE(back->body == c.body) << change_to_json(c).dump();
  }
  EXPECT_FALSE(change_from_json(Json{{"kind", "teleport"}}));
  EXPECT_FALSE(change_from_json(Json{{"no", "kind"}}));

  auto out = run_script(3, raf::test::kRound3Parts,
                        [](Script& s) { raf::test::round3_first_half(s, kDelay); });
  auto back = state_from_json(Json::parse(state_to_json(out.state).dump()));
  ASSERT_TRUE(back);
  EXPECT_TRUE(*back == out.state);
}

TEST(EngineProto, WireStateValidatesAgainstTheSchema) {
  auto out = run_script(3, raf::test::kRound3Parts,
                        [](Script& s) { raf::test::round3_first_half(s, kDelay); });
  auto msg = to_proto(out.state);
  msg.seq = 1;
  msg.stamp_ns = kT0;
  auto decoded = proto::decode<proto::RefereeState>(proto::encode(msg));
  ASSERT_TRUE(decoded) << decoded.error().message;
  EXPECT_EQ(decoded->score, 3);
  EXPECT_EQ(decoded->parts.at(0).color, "White");  // 40 delivered
  EXPECT_EQ(decoded->parts.at(2).color, "Green");  // 42 untouched
  for (auto e : out.events) {
    e.seq = 1;
    e.stamp_ns = kT0;
    auto ev = proto::decode<proto::RefereeEvent>(proto::encode(e));
    EXPECT_TRUE(ev) << ev.error().message;
  }
}

TEST(Replay, BadLinesAreCountedAndSkipped) {
  Script s(kT0, raf::test::kStartSlots);
  s.move(40, "out1").hold(1.5);
  auto lines = s.jsonl();
  lines.insert(lines.begin() + 3, "not json");
  lines.insert(lines.begin() + 5, R"({"t_capture_ns": "soon", "parts": []})");
  auto r = replay(lines, 1, *parse_parts_spec("40:B"), env().ctx());
  EXPECT_EQ(r.bad_lines, 2);
  EXPECT_EQ(r.state.score(), 1);
  EXPECT_FALSE(parse_parts_spec("40:Q"));
  EXPECT_FALSE(parse_parts_spec("x:B"));
  EXPECT_FALSE(parse_parts_spec(""));
}

}  // namespace

// Every change type has its own name and survives the journal's JSON form.
TEST(Engine, EveryChangeKindRoundTripsThroughItsJournalForm) {
  const std::vector<ChangeBody> bodies = {DetectionsFrame{kT0, {{40, 1.5, 2.5}}, 0.4, "cam0", 17},
                                          TrialStarted{kT0, 3, 2},
                                          TrialStopped{kT0},
                                          RunStarted{kT0, 3, 2, 1, {{1, 40, "B"}}},
                                          RunStopped{kT0, 12.5},
                                          RoundSet{kT0, 3},
                                          ManualScore{kT0, -1, "robot pushed a part", "operator"},
                                          ResetRun{kT0, "operator"},
                                          Tick{kT0, 4.0}};
  ASSERT_EQ(bodies.size(), std::variant_size_v<ChangeBody>);
  std::set<std::string> kinds;
  for (std::size_t i = 0; i < bodies.size(); ++i) {
    ASSERT_EQ(bodies[i].index(), i);
    const Change change{"test", bodies[i]};
    kinds.insert(change_kind(change));
    auto back = change_from_json(change_to_json(change));
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->origin, "test");
    EXPECT_EQ(back->body, change.body) << change_kind(change);
  }
  EXPECT_EQ(kinds.size(), bodies.size());
  EXPECT_FALSE(
      change_from_json({{"kind", "teleport"}, {"origin", "x"}, {"change", Json::object()}}));
}
