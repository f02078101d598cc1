// raf-referee --replay as users and outside checks run it: recorded
// detections (JSON lines) in, the final state and the events out.
#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <map>

#include "raf/proto/codec.hpp"
#include "raf/test/ports.hpp"
#include "raf/test/process.hpp"
#include "raf/test/temp_dir.hpp"
#include "scenario.hpp"

namespace {

using raf::proto::Json;
using raf::test::Script;

constexpr std::int64_t kT0 = 1'765'678'000'000'000'000;

struct Replayed {
  int exit_code = -1;
  Json out;
};

Replayed replay_lines(const std::vector<std::string>& lines, int round, const std::string& parts,
                      const std::string& extra = "--machine-delay-s 2") {
  raf::test::TempDir dir("referee-replay");
  const auto file = dir.path() / "run.jsonl";
  {
    std::ofstream out(file);
    for (const auto& line : lines) out << line << "\n";
  }
  auto r = raf::test::run_capture(raf::test::binary("services/referee/raf-referee") + " --replay " +
                                  file.string() + " --round " + std::to_string(round) +
                                  " --parts " + parts + " " + extra);
  Replayed out{r.exit_code, Json::parse(r.out, nullptr, false)};
  return out;
}

Replayed replay(const std::function<void(Script&)>& fn, int round, const std::string& parts,
                const std::string& extra = "--machine-delay-s 2") {
  Script s(kT0, raf::test::kStartSlots);
  fn(s);
  return replay_lines(s.jsonl(), round, parts, extra);
}

// The whole round-3 run as recorded lines (8 points).
std::vector<raf::proto::Detections> round3_frames() {
  Script s(kT0, raf::test::kStartSlots);
  raf::test::round3_first_half(s, 2);
  raf::test::round3_second_half(s, 2);
  return s.frames();
}

std::vector<std::string> encode_all(const std::vector<raf::proto::Detections>& frames) {
  std::vector<std::string> lines;
  for (const auto& f : frames) lines.push_back(raf::proto::encode(f));
  return lines;
}

// Every stamp the camera made moved by `ns` from frame `from` on.
std::vector<raf::proto::Detections> shifted(std::vector<raf::proto::Detections> frames,
                                            std::int64_t ns, std::size_t from = 0) {
  for (std::size_t i = from; i < frames.size(); ++i) {
    frames[i].t_capture_ns += ns;
    frames[i].stamp_ns += ns;
  }
  return frames;
}

// A copy of frame `at` stamped `ahead_ns` later, inserted after it.
std::vector<raf::proto::Detections> with_one_frame_ahead(std::vector<raf::proto::Detections> frames,
                                                         std::size_t at, std::int64_t ahead_ns) {
  auto bad = frames.at(at);
  bad.t_capture_ns += ahead_ns;
  bad.stamp_ns += ahead_ns;
  frames.insert(frames.begin() + static_cast<std::ptrdiff_t>(at) + 1, bad);
  return frames;
}

// Each part's arrival time (-1: not delivered).
std::map<int, double> arrivals(const Json& out) {
  std::map<int, double> a;
  for (const auto& p : out["parts"]) {
    a[p["id"].get<int>()] = p["arrival_s"].is_number() ? p["arrival_s"].get<double>() : -1.0;
  }
  return a;
}

void expect_same_run(const Replayed& base, const Replayed& other, double arrival_tolerance_s,
                     const std::string& what) {
  ASSERT_EQ(other.exit_code, 0) << what;
  EXPECT_EQ(other.out["score"], base.out["score"]) << what;
  EXPECT_EQ(other.out["delivered"], base.out["delivered"]) << what;
  const auto a = arrivals(base.out), b = arrivals(other.out);
  for (const auto& [id, t] : a) {
    EXPECT_NEAR(b.at(id), t, arrival_tolerance_s) << what << ": part " << id;
  }
  EXPECT_NEAR(other.out["run_time_s"].get<double>(), base.out["run_time_s"].get<double>(),
              arrival_tolerance_s + 0.1)
      << what;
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

// The measured symptom: one frame stamped 30 s ahead (an NTP step on the Pi)
// turned a recorded 8 into a 5; far in the future, it made run_time_s 7.4e9.
TEST(RefereeReplay, OneFrameStampedAheadInsertedScoresTheSame) {
  const auto frames = round3_frames();
  const auto base = replay_lines(encode_all(frames), 3, raf::test::kRound3Parts);
  ASSERT_EQ(base.exit_code, 0);
  ASSERT_EQ(base.out["score"], 8);
  for (const std::int64_t ahead :
       {std::int64_t{30'000'000'000}, std::int64_t{7'400'000'000} * 1'000'000'000}) {
    // Early in the run (before the first delivery) and in the middle.
    for (const std::size_t at : {std::size_t{10}, frames.size() / 2}) {
      const auto what =
          "+" + std::to_string(ahead / 1'000'000'000) + " s at frame " + std::to_string(at);
      auto r = replay_lines(encode_all(with_one_frame_ahead(frames, at, ahead)), 3,
                            raf::test::kRound3Parts);
      expect_same_run(base, r, 1e-6, what);
      ASSERT_EQ(r.out["cameras"].size(), 1u) << what;
      EXPECT_EQ(r.out["cameras"][0]["dropped_future"], 1) << what;
      EXPECT_EQ(r.out["cameras"][0]["offset_jumps"], 0) << what;
      EXPECT_TRUE(r.out["cameras"][0]["warning"].is_string()) << what;
    }
  }
}

TEST(RefereeReplay, EveryStampAnHourOffScoresTheSame) {
  const auto frames = round3_frames();
  const auto base = replay_lines(encode_all(frames), 3, raf::test::kRound3Parts);
  ASSERT_EQ(base.out["score"], 8);
  for (const std::int64_t off :
       {std::int64_t{3'600'000'000'000}, -std::int64_t{3'600'000'000'000}}) {
    auto r = replay_lines(encode_all(shifted(frames, off)), 3, raf::test::kRound3Parts);
    expect_same_run(base, r, 1e-6, "offset " + std::to_string(off / 1'000'000'000) + " s");
    EXPECT_EQ(r.out["cameras"][0]["dropped_future"], 0);
    EXPECT_TRUE(r.out["cameras"][0]["warning"].is_null());
  }
}

TEST(RefereeReplay, TheCameraClockSteppingMidRunScoresTheSame) {
  const auto frames = round3_frames();
  const auto base = replay_lines(encode_all(frames), 3, raf::test::kRound3Parts);
  ASSERT_EQ(base.out["score"], 8);
  for (const std::int64_t step : {std::int64_t{30'000'000'000}, -std::int64_t{30'000'000'000}}) {
    auto r = replay_lines(encode_all(shifted(frames, step, frames.size() / 3)), 3,
                          raf::test::kRound3Parts);
    // Frames keep their times: the arrivals are those of the clean run.
    expect_same_run(base, r, 1e-6, "step " + std::to_string(step / 1'000'000'000) + " s");
    EXPECT_EQ(r.out["cameras"][0]["offset_jumps"], 1);
    EXPECT_NEAR(r.out["cameras"][0]["last_jump_s"].get<double>(), -step / 1e9, 0.01);
    EXPECT_EQ(r.out["frames"], base.out["frames"]);
  }
}

// raf-tap lines keep the recorder's receive time; the camera's stamps an hour
// off, one of them 30 s ahead, change nothing.
TEST(RefereeReplay, TapLinesUseTheRecordersReceiveTime) {
  const auto frames = round3_frames();
  const auto base = replay_lines(encode_all(frames), 3, raf::test::kRound3Parts);
  auto bad = with_one_frame_ahead(shifted(frames, 3'600'000'000'000), 40, 30'000'000'000);
  std::vector<std::string> lines;
  std::int64_t recv = 1'765'000'000'000'000'000;
  for (std::size_t i = 0; i < bad.size(); ++i) {
    if (i != 41) recv += 100'000'000;  // the inserted frame came right after its original
    lines.push_back(Json{{"recv_ns", recv + static_cast<std::int64_t>(i % 3) * 2'000'000},
                         {"topic", "detections"},
                         {"valid", true},
                         {"msg", Json::parse(raf::proto::encode(bad[i]))}}
                        .dump());
  }
  auto r = replay_lines(lines, 3, raf::test::kRound3Parts);
  expect_same_run(base, r, 0.005, "tap lines");
  EXPECT_EQ(r.out["cameras"][0]["dropped_future"], 1);
}

// raf-check shows each camera's clock: from a referee.state, and from raf-tap
// records of detections (receive time and stamp), with the bad stamps.
TEST(RafCheck, ShowsTheCamerasClocks) {
  raf::test::TempDir dir("raf-check-clocks");
  const auto file = dir.path() / "tap.jsonl";
  {
    std::ofstream out(file);
    auto frames =
        with_one_frame_ahead(shifted(round3_frames(), 3'600'000'000'000), 40, 30'000'000'000);
    std::int64_t recv = 1'765'000'000'000'000'000;
    for (std::size_t i = 0; i < 100; ++i) {
      if (i != 41) recv += 100'000'000;
      auto msg = Json::parse(raf::proto::encode(frames[i]));
      msg["t_capture_ns"] = recv - 5'000'000 + 3'600'000'000'000;  // an hour ahead, 5 ms late
      if (i == 41) msg["t_capture_ns"] = msg["t_capture_ns"].get<std::int64_t>() + 30'000'000'000;
      out << Json{{"recv_ns", recv}, {"topic", "detections"}, {"valid", true}, {"msg", msg}}.dump()
          << "\n";
    }
  }
  const auto check = raf::test::binary("services/tools/raf-check");
  auto r = raf::test::run_capture(check + " --stdin < " + file.string());
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("camera test: clock +3599.995 s against the recorder"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("dropped 1 from the future / 0 too old, 0 clock steps; WARNING"),
            std::string::npos)
      << r.out;
  auto example = raf::test::run_capture(check + " " + std::string(RAF_SOURCE_DIR) +
                                        "/proto/examples/referee.state.json");
  EXPECT_EQ(example.exit_code, 0) << example.out;
  EXPECT_NE(example.out.find("camera cam0: clock +3600.004 s against the referee host"),
            std::string::npos)
      << example.out;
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
