// A rehearsal event, driven end to end in one process: three teams, three
// rounds, several runs each. The clock's state machine (raf::clock::Clock)
// starts each trial with a seed from the OS's random source and draws each
// run; its clock.run messages and the camera's frames go to the real
// referee service over inproc:// sockets; time is a ManualTime the test
// moves, so nothing sleeps. Then:
//   - the standings from the journal match the rules worked out here by
//     hand from the draws (a point per stage a part completes: A, B, the
//     outgoing warehouse; per round each team's best run by score, parts
//     delivered, time; overall the sums of the rounds' best runs);
//   - re-scoring the recording (detections, clock.run, referee.event as
//     raf-tap writes them) and the journal reproduces every run's score.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>

#include "engine_env.hpp"
#include "raf/clock/clock.hpp"
#include "raf/clock/display_state.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/referee.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/replay.hpp"
#include "raf/referee/service.hpp"
#include "raf/referee/standings.hpp"
#include "raf/test/ports.hpp"
#include "raf/test/process.hpp"
#include "raf/test/temp_dir.hpp"
#include "raf/time_source.hpp"
#include "raf/zmq_util.hpp"
#include "scenario.hpp"

namespace raf::referee {
namespace {

using namespace std::chrono_literals;
constexpr double kDelay = 2.0;  // machine delay, seconds
constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kS = 1'000'000'000;

// What a team's robot does in one run: how many stages each slot's part
// completes (its route is A, B, out for red; B, out for green; out for
// blue), and how long it waits before it starts.
struct Plan {
  std::vector<int> stages;  // per slot 1..4
  double wait_s = 0.5;
};

// The rules by hand: a part gives a point per stage it completes, at most
// its route (red 3, green 2, blue 1); it is delivered when it completed all.
int route_length(const std::string& type) {
  return type == "R" ? 3 : type == "G" ? 2 : 1;
}

struct HandRun {
  std::string team;
  int round = 1;
  int score = 0, delivered = 0;
  double time_s = 0;
};

struct HandTeam {
  std::string team;
  int score = 0, delivered = 0;
  double time_s = 0;
  int runs = 0;
};

// The rules' ranking: score, then parts delivered, then the shorter time.
bool hand_better(int score_a, int del_a, double time_a, int score_b, int del_b, double time_b) {
  if (score_a != score_b) return score_a > score_b;
  if (del_a != del_b) return del_a > del_b;
  return time_a < time_b;
}

struct TempJournal {
  std::filesystem::path file = std::filesystem::temp_directory_path() /
                               ("raf-event-" + std::to_string(::getpid()) + ".sqlite");
  TempJournal() { remove(); }
  ~TempJournal() { remove(); }
  void remove() {
    for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(file.string() + suffix);
  }
};

class RehearsalEvent : public ::testing::Test {
 protected:
  void SetUp() override {
    detections_ = make_socket(zmq_, zmq::socket_type::xpub, ZmqSettings{});
    detections_.bind("inproc://detections");
    clock_pub_ = make_socket(zmq_, zmq::socket_type::xpub, ZmqSettings{});
    clock_pub_.bind("inproc://clock");
    options_.detections_connect = "inproc://detections";
    options_.clock_connect = "inproc://clock";
    options_.pub_bind = "inproc://referee";
    options_.cmd_bind = "inproc://referee-cmd";
    options_.journal = journal_.file;
    options_.teams = teams_;
    auto service = RefereeService::open(options_, env_.field, env_.rules, zmq_, time_);
    ASSERT_TRUE(service) << service.error().message;
    service_ = std::move(*service);
    events_ = make_socket(zmq_, zmq::socket_type::sub, ZmqSettings{});
    events_.set(zmq::sockopt::subscribe, proto::RefereeEvent::kTopic);
    events_.connect("inproc://referee");
    for (zmq::socket_t* pub : {&detections_, &clock_pub_}) {
      pub->set(zmq::sockopt::rcvtimeo, 2000);
      zmq::message_t subscription;
      ASSERT_TRUE(pub->recv(subscription)) << "the referee never subscribed";
    }
    service_->poll_once(10ms);
  }

  // One line as raf-tap records it, stamped in the test's one time base.
  void record(const std::string& topic, const std::string& body) {
    tap_.push_back(
        Json{{"recv_ns", time_.mono_ns()}, {"topic", topic}, {"msg", Json::parse(body)}}.dump());
  }

  // The referee's events so far, recorded as a tap on referee.event would.
  void drain_events() {
    for (;;) {
      auto got = recv_topic_message(events_, 0ms);
      if (got.status != RecvStatus::Ok) return;
      record(got.message.topic, got.message.body);
    }
  }

  void publish(const proto::ClockRun& m) {
    const std::string body = proto::encode(m);
    record(proto::ClockRun::kTopic, body);
    send_topic_message(clock_pub_, proto::ClockRun::kTopic, body);
    service_->poll_once(100ms);
    drain_events();
  }

  // The clock applies an operator's change now and publishes what it caused.
  void clock(const clock::Change& change) {
    auto out = clock_.apply(clock_state_, change, time_.mono_ns());
    ASSERT_FALSE(out.error) << *out.error;
    clock_state_ = out.state;
    for (const auto& e : out.events) {
      auto m = clock::make_run_message(clock_, clock_state_, e, time_.mono_ns());
      m.seq = ++clock_seq_;
      m.stamp_ns = time_.wall_ns();
      publish(m);
    }
  }

  void frames(const raf::test::Script& script) {
    for (const auto& frame : script.frames()) {
      time_.advance(100 * kMs);
      const std::string body = proto::encode(frame);
      record(proto::Detections::kTopic, body);
      send_topic_message(detections_, proto::Detections::kTopic, body);
      service_->poll_once(100ms);
      drain_events();
    }
  }

  // One run: the clock draws, the robot follows the plan, the clock stops
  // it. Returns the run as worked out by hand.
  HandRun run(const std::string& team, int round, const Plan& plan) {
    clock(clock::StartRun{});
    const auto draw = clock_state_.draw;
    EXPECT_EQ(draw.size(), 4u);
    raf::test::Script s(time_.mono_ns() + 3600 * kS, raf::test::kStartSlots);
    s.hold(plan.wait_s);
    HandRun hand{team, round, 0, 0, 0};
    for (const auto& part : draw) {
      const int stages = std::min(plan.stages.at(part.slot - 1), route_length(part.type));
      std::vector<std::string> route;
      if (part.type == "R") route.push_back("A1_in");
      if (part.type != "B") route.push_back("B1_in");
      route.push_back("out" + std::to_string(part.slot));
      for (int i = 0; i < stages; ++i) {
        const bool machine = i + 1 < static_cast<int>(route.size());
        s.move(part.id, route[i]).hold(machine ? 1.5 + kDelay : 1.5);
      }
      hand.score += stages;
      hand.delivered += stages == route_length(part.type) ? 1 : 0;
    }
    s.hold(0.3);
    frames(s);
    clock(clock::StopRun{});
    hand.time_s = clock_.run_time_s(clock_state_, time_.mono_ns());
    return hand;
  }

  // A team's trial in a round: a seed from the OS's random source, as the
  // service reads it, and the runs spaced as the round's rules want.
  void trial(const std::string& team, int round, const std::vector<Plan>& plans) {
    clock::StartTrial start;
    start.round = round;
    start.team = team;
    start.seed = (std::uint64_t{random_()} << 32) | random_();
    clock(start);
    EXPECT_FALSE(clock_state_.rehearsal);
    for (std::size_t i = 0; i < plans.size(); ++i) {
      if (i > 0) time_.advance(61 * kS);  // the start spacing of rounds 2 and 3
      hand_runs_.push_back(run(team, round, plans[i]));
    }
    clock(clock::StopTrial{});
    time_.advance(5 * kS);
  }

  Teams teams_{{{"alpha", "Team Alpha"}, {"beta", "Team Beta"}, {"gamma", "Team Gamma"}}};
  zmq::context_t zmq_;
  ManualTime time_;
  TempJournal journal_;
  raf::test::EngineEnv env_{kDelay};
  clock::Clock clock_{clock::ClockConfig{env_.rules, 0, "", false, teams_}};
  clock::ClockState clock_state_;
  std::uint64_t clock_seq_ = 0;
  ServiceOptions options_;
  zmq::socket_t detections_, clock_pub_, events_;
  std::unique_ptr<RefereeService> service_;
  std::random_device random_;
  std::vector<std::string> tap_;
  std::vector<HandRun> hand_runs_;
};

TEST_F(RehearsalEvent, ThreeTeamsThreeRoundsStandingsByHandAndEveryRunReScored) {
  // Round by round, each team in turn; some teams take a second run.
  const Plan all{{3, 3, 3, 3}}, three{{3, 3, 3, 0}}, two{{3, 3, 0, 0}}, first_stage{{1, 1, 1, 1}};
  const Plan slow_all{{3, 3, 3, 3}, 6.0};
  for (int round = 1; round <= 3; ++round) {
    trial("alpha", round, {round == 3 ? three : all});
    trial("beta", round, {two, round == 1 ? slow_all : first_stage});
    trial("gamma", round, {first_stage, three});
  }
  ASSERT_EQ(hand_runs_.size(), 15u);

  // ---- The standings, from the journal, against the rules by hand ------
  auto journal = Journal::open(journal_.file);
  ASSERT_TRUE(journal) << journal.error().message;
  auto trials = (*journal)->history();
  ASSERT_TRUE(trials) << trials.error().message;
  std::vector<RunRecord> runs;
  for (const auto& t : *trials)
    for (const auto& r : t.runs) runs.push_back(r.run);
  ASSERT_EQ(runs.size(), hand_runs_.size());
  for (std::size_t i = 0; i < runs.size(); ++i) {
    EXPECT_EQ(runs[i].team, hand_runs_[i].team) << "run " << i;
    EXPECT_EQ(runs[i].score, hand_runs_[i].score) << "run " << i << " of " << runs[i].team;
    EXPECT_EQ(runs[i].delivered, hand_runs_[i].delivered) << "run " << i;
    EXPECT_NEAR(runs[i].time_s, hand_runs_[i].time_s, 1e-6) << "run " << i;
  }
  const Standings standings = compute_standings(runs, teams_, env_.rules);

  // By hand: each team's best run of each round, then the sums.
  std::map<std::pair<int, std::string>, HandRun> best;
  for (const auto& r : hand_runs_) {
    auto it = best.find({r.round, r.team});
    if (it == best.end() || hand_better(r.score, r.delivered, r.time_s, it->second.score,
                                        it->second.delivered, it->second.time_s))
      best[{r.round, r.team}] = r;
  }
  std::map<std::string, HandTeam> totals;
  for (const auto& [key, r] : best) {
    auto& t = totals[key.second];
    t.team = key.second;
    t.score += r.score;
    t.delivered += r.delivered;
    t.time_s += r.time_s;
  }
  for (const auto& r : hand_runs_) ++totals[r.team].runs;
  std::vector<HandTeam> order;
  for (const auto& [id, t] : totals) order.push_back(t);
  std::sort(order.begin(), order.end(), [](const HandTeam& a, const HandTeam& b) {
    return hand_better(a.score, a.delivered, a.time_s, b.score, b.delivered, b.time_s);
  });
  ASSERT_EQ(standings.overall.size(), 3u);
  for (std::size_t i = 0; i < order.size(); ++i) {
    const auto& got = standings.overall[i];
    EXPECT_EQ(got.team, order[i].team) << "place " << i + 1;
    EXPECT_EQ(got.score, order[i].score) << got.team;
    EXPECT_EQ(got.delivered, order[i].delivered) << got.team;
    EXPECT_NEAR(got.time_s, order[i].time_s, 1e-6) << got.team;
    EXPECT_EQ(got.runs, order[i].runs) << got.team;
    const bool tied =
        i > 0 && !hand_better(order[i - 1].score, order[i - 1].delivered, order[i - 1].time_s,
                              order[i].score, order[i].delivered, order[i].time_s);
    EXPECT_EQ(got.rank, tied ? standings.overall[i - 1].rank : static_cast<int>(i) + 1);
    std::printf("  %d. %-6s score %d, delivered %d, %.1f s over %d runs\n", got.rank,
                got.team.c_str(), got.score, got.delivered, got.time_s, got.runs);
  }
  ASSERT_EQ(standings.per_round.size(), 3u);
  for (const auto& rs : standings.per_round) {
    ASSERT_EQ(rs.entries.size(), 3u) << "round " << rs.round;
    for (std::size_t i = 0; i + 1 < rs.entries.size(); ++i) {
      const auto& a = best.at({rs.round, rs.entries[i].team});
      const auto& b = best.at({rs.round, rs.entries[i + 1].team});
      EXPECT_FALSE(hand_better(b.score, b.delivered, b.time_s, a.score, a.delivered, a.time_s))
          << "round " << rs.round << ": " << rs.entries[i + 1].team << " should be ahead";
    }
    for (const auto& e : rs.entries) EXPECT_EQ(e.best.score, best.at({rs.round, e.team}).score);
  }
  // Round 1 is all blue: alpha's four parts and gamma's first run (one
  // stage each: delivered) are the same run to the tenth of a second, and
  // share first place; beta's four came slower and are third.
  const auto& round1 = standings.per_round[0].entries;
  EXPECT_EQ(round1[0].team, "alpha");
  EXPECT_EQ(round1[1].team, "gamma");
  EXPECT_EQ(round1[2].team, "beta");
  EXPECT_EQ(round1[0].rank, 1);
  EXPECT_EQ(round1[1].rank, 1);
  EXPECT_EQ(round1[2].rank, 3);
  for (const auto& e : round1) EXPECT_EQ(e.best.score, 4) << e.team;

  // ---- Re-scoring the record reproduces every run ----------------------
  auto changes = (*journal)->changes();
  ASSERT_TRUE(changes) << changes.error().message;
  const auto from_journal = compare_runs(runs, rescore_changes(*changes, env_.ctx()));
  ASSERT_EQ(from_journal.size(), runs.size());
  for (const auto& c : from_journal) EXPECT_TRUE(c.same()) << comparisons_to_text({c});

  const Rescored recorded = rescore_recording(tap_, env_.ctx());
  EXPECT_EQ(recorded.bad_lines, 0) << (recorded.errors.empty() ? "" : recorded.errors.front());
  const auto from_recording = compare_runs(recorded.live, recorded.rescored);
  ASSERT_EQ(from_recording.size(), runs.size());
  int same = 0;
  for (const auto& c : from_recording) {
    EXPECT_TRUE(c.same()) << comparisons_to_text({c});
    same += c.same() ? 1 : 0;
  }
  // The recording's live results are the journal's.
  const auto live_vs_journal = compare_runs(runs, recorded.live);
  EXPECT_EQ(live_vs_journal.size(), runs.size());
  for (const auto& c : live_vs_journal) EXPECT_TRUE(c.same()) << comparisons_to_text({c});
  std::printf(
      "  %zu runs; journal re-scored: %zu same; recording (%d frames, %d clock messages) "
      "re-scored: %d same\n",
      runs.size(), from_journal.size(), recorded.frames, recorded.clock_messages, same);
}

// The same event's journal through the command line: `raf-referee
// standings` writes the table, CSV and JSON; `--replay JOURNAL` re-scores
// every run with no other argument (the journal keeps the timings in force).
TEST_F(RehearsalEvent, TheCommandLineGivesTheSameStandingsAndReScoresTheJournal) {
  const Plan all{{3, 3, 3, 3}}, two{{3, 3, 0, 0}};
  trial("alpha", 1, {two});
  trial("beta", 1, {all});
  trial("gamma", 2, {all, two});
  service_.reset();  // the journal closed, as after the event
  const std::string bin = raf::test::binary("services/referee/raf-referee");
  const auto dir =
      std::filesystem::temp_directory_path() / ("raf-event-cli-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto csv = dir / "standings.csv", json = dir / "standings.json";
  auto out =
      raf::test::run_capture(bin + " standings --journal " + journal_.file.string() + " --csv " +
                             csv.string() + " --json " + json.string() + " 2>&1");
  ASSERT_EQ(out.exit_code, 0) << out.out;
  EXPECT_NE(out.out.find("Team Beta"), std::string::npos) << out.out;
  auto doc = load_json_file(json);
  ASSERT_TRUE(doc) << doc.error().message;
  const auto& overall = (*doc)["overall"];
  ASSERT_EQ(overall.size(), 3u);
  // beta delivered all four blue parts, alpha two; gamma's round-2 run sums alone.
  int alpha = 0, beta = 0;
  for (const auto& t : overall) {
    if (t["team"] == "alpha") alpha = t["score"].get<int>();
    if (t["team"] == "beta") beta = t["score"].get<int>();
  }
  EXPECT_EQ(beta, 4);
  EXPECT_EQ(alpha, 2);
  std::ifstream in(csv);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header.rfind("scope,rank,team,name,score,delivered,time_s", 0), 0u) << header;

  auto replayed = raf::test::run_capture(bin + " --replay " + journal_.file.string() + " 2>&1");
  EXPECT_EQ(replayed.exit_code, 0) << replayed.out;
  EXPECT_NE(replayed.out.find("4 runs compared, 0 different"), std::string::npos) << replayed.out;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace raf::referee
