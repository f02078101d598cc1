// raf-referee --replay as users and outside checks run it: recorded
// detections (JSON lines) in, the final state and the events out.
#include <gtest/gtest.h>

#include <fstream>
#include <functional>

#include "process.hpp"
#include "raf/proto/codec.hpp"
#include "scenario.hpp"

namespace {

using raf::proto::Json;
using raf::test::Script;

constexpr std::int64_t kT0 = 1'765'678'000'000'000'000;

struct Replayed {
  int exit_code = -1;
  Json out;
};

Replayed replay(const std::function<void(Script&)>& fn, int round, const std::string& parts,
                const std::string& extra = "--machine-delay-s 2") {
  raf::test::TempDir dir("referee-replay");
  Script s(kT0, raf::test::kStartSlots);
  fn(s);
  const auto file = dir.path() / "run.jsonl";
  {
    std::ofstream out(file);
    for (const auto& line : s.jsonl()) out << line << "\n";
  }
  auto r = raf::test::run_capture(raf::test::binary("services/referee/raf-referee") + " --replay " +
                                  file.string() + " --round " + std::to_string(round) +
                                  " --parts " + parts + " " + extra);
  Replayed out{r.exit_code, Json::parse(r.out, nullptr, false)};
  return out;
}

TEST(RefereeReplay, ScriptedRound3RunIsExactly8) {
  auto r = replay(
      [](Script& s) {
        raf::test::round3_first_half(s, 2);
        raf::test::round3_second_half(s, 2);
      },
      3, raf::test::kRound3Parts);
  ASSERT_EQ(r.exit_code, 0);
  ASSERT_TRUE(r.out.is_object());
  EXPECT_EQ(r.out["score"], 8);
  EXPECT_EQ(r.out["delivered"], 4);
  ASSERT_EQ(r.out["parts"].size(), 4u);
  double last_arrival = 0;
  for (const auto& p : r.out["parts"]) {
    EXPECT_EQ(p["type"], "B");
    EXPECT_EQ(p["state"], "Done");
    ASSERT_TRUE(p["arrival_s"].is_number()) << p.dump();
    EXPECT_GT(p["arrival_s"].get<double>(), last_arrival);  // delivered in id order here
    last_arrival = p["arrival_s"].get<double>();
  }
  int delivered_events = 0;
  for (const auto& e : r.out["events"]) delivered_events += e["type"] == "delivered";
  EXPECT_EQ(delivered_events, 4);
}

TEST(RefereeReplay, TheShippedDelayIsUsedUnlessOverridden) {
  // With the shipped 30 s delay the red part is still in machine A.
  auto r = replay([](Script& s) { s.move(43, "A1_in").hold(5); }, 3, raf::test::kRound3Parts, "");
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out["parts"][3]["state"], "OnProcess");
  EXPECT_EQ(r.out["parts"][3]["type"], "R");
  EXPECT_EQ(r.out["score"], 1);
}

TEST(RefereeReplay, WrongPlacementScores0) {
  auto r = replay([](Script& s) { s.move(40, "A1_in").hold(2).move(41, "B1_in").hold(2); }, 1,
                  "40:B,41:B,42:B,43:B");
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out["score"], 0);
  int wrong = 0;
  for (const auto& e : r.out["events"]) wrong += e["type"] == "wrong_placement";
  EXPECT_EQ(wrong, 2);
}

TEST(RefereeReplay, APartCarriedThroughAZoneScores0) {
  auto r = replay(
      [](Script& s) {
        s.move_to(40, raf::test::place("west")).hold(0.2);
        s.move_to(40, raf::test::place("east"), 300).hold(2);
      },
      1, "40:B,41:B,42:B,43:B");
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out["score"], 0);
  EXPECT_EQ(r.out["parts"][0]["state"], "OnField");
}

TEST(RefereeReplay, UsageErrorsExitNonZero) {
  const auto bin = raf::test::binary("services/referee/raf-referee");
  EXPECT_NE(
      raf::test::run_capture(bin + " --replay /nonexistent.jsonl --round 1 --parts 40:B").exit_code,
      0);
  raf::test::TempDir dir("referee-replay-bad");
  { std::ofstream(dir.path() / "x.jsonl") << "{}\n"; }
  const auto f = (dir.path() / "x.jsonl").string();
  EXPECT_NE(raf::test::run_capture(bin + " --replay " + f + " --round 4 --parts 40:B").exit_code,
            0);
  EXPECT_NE(raf::test::run_capture(bin + " --replay " + f + " --round 1 --parts 40:Z").exit_code,
            0);
  EXPECT_NE(raf::test::run_capture(bin + " --replay " + f + " --round 1 --parts 40:B").exit_code,
            0);  // no valid line
}

}  // namespace
