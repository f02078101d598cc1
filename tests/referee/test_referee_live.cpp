// raf-referee as a real process on loopback: detections and clock.run fed by
// the test's own publishers, referee.state read back by a subscriber,
// commands through the command socket and through raf-ctl; kill -9 and a
// restart on the same journal; CurveZMQ with an allow-list.
#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <functional>
#include <limits>
#include <thread>

#include "raf/command_server.hpp"
#include "raf/json_file.hpp"
#include "raf/proto/all.hpp"
#include "raf/referee/replay.hpp"
#include "raf/runtime.hpp"
#include "raf/test/ports.hpp"
#include "raf/test/process.hpp"
#include "raf/test/temp_dir.hpp"
#include "scenario.hpp"

namespace {

using namespace std::chrono_literals;
using raf::proto::Json;
using raf::test::Process;
using raf::test::Script;

constexpr double kDelay = 2.0;  // match seconds
// Frames are published in real time (the referee maps each camera's stamps
// onto its own clock, so frames can only come as fast as they are stamped),
// at kSpeed times the match's pace: the dwell and the delay are scaled.
constexpr double kSpeed = 4.0;
constexpr double kFrameS = Script::kFrameS / kSpeed;

Script fast_script(std::int64_t t0_ns) {
  return Script(t0_ns, raf::test::kStartSlots, kFrameS);
}

struct Received {
  std::vector<raf::proto::RefereeState> states;
  std::vector<raf::proto::RefereeEvent> events;
};

// The referee and everything around it: publishers it subscribes to, a
// subscriber to what it publishes, free ports, a temporary journal.
class Rig {
 public:
  explicit Rig(std::vector<std::string> extra_args = {})
      : dir_("referee-live"), extra_(std::move(extra_args)) {
    det_ep_ = raf::test::loopback(raf::test::free_port());
    clock_ep_ = raf::test::loopback(raf::test::free_port());
    pub_ep_ = raf::test::loopback(raf::test::free_port());
    cmd_ep_ = raf::test::loopback(raf::test::free_port());
    det_ = xpub(det_ep_);
    clock_ = xpub(clock_ep_);
    sub_ = subscriber();
  }

  void start() {
    std::vector<std::string> argv = {raf::test::binary("services/referee/raf-referee"),
                                     "--journal",
                                     (dir_.path() / "referee.sqlite").string(),
                                     "--detections",
                                     det_ep_,
                                     "--clock",
                                     clock_ep_,
                                     "--pub",
                                     pub_ep_,
                                     "--cmd",
                                     cmd_ep_,
                                     "--machine-delay-s",
                                     std::to_string(kDelay / kSpeed),
                                     "--dwell-s",
                                     std::to_string(1.0 / kSpeed),
                                     "--log-level",
                                     "warn",
                                     "--insecure"};  // tests/auth covers the keys
    argv.insert(argv.end(), extra_.begin(), extra_.end());
    referee_ = std::make_unique<Process>(argv, dir_.path() / "referee.log");
  }
  void kill9() { referee_->stop(SIGKILL); }
  int stop() { return referee_->stop(SIGTERM); }
  bool running() { return referee_ && referee_->running(); }

  // Waits until the referee's SUB has subscribed to our publisher.
  bool wait_subscribed(zmq::socket_t& pub, std::chrono::milliseconds timeout = 5s) {
    zmq::pollitem_t item{pub.handle(), 0, ZMQ_POLLIN, 0};
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (zmq::poll(&item, 1, 50ms) <= 0) continue;
      zmq::message_t m;
      if (pub.recv(m, zmq::recv_flags::dontwait) && m.size() > 0 &&
          static_cast<const char*>(m.data())[0] == 1) {
        return true;
      }
    }
    return false;
  }
  bool wait_ready() {
    return wait_subscribed(det_) && wait_subscribed(clock_) &&
           wait_state([](const auto&) { return true; }, 5s).has_value();
  }

  void publish_detections(const raf::proto::Detections& d) {
    raf::send_topic_message(det_, raf::proto::Detections::kTopic, raf::proto::encode(d));
  }
  // Frames [begin, end) at the pace of their frame numbers (kFrameS each),
  // the first one now.
  void publish_paced(const std::vector<raf::proto::Detections>& frames, std::size_t begin,
                     std::size_t end) {
    const auto start = std::chrono::steady_clock::now();
    for (std::size_t i = begin; i < end && i < frames.size(); ++i) {
      const auto due =
          start + std::chrono::nanoseconds(static_cast<std::int64_t>(
                      static_cast<double>(frames[i].frame - frames[begin].frame) * kFrameS * 1e9));
      std::this_thread::sleep_until(due);
      publish_detections(frames[i]);
    }
  }
  void publish_raw(zmq::socket_t& pub, const std::vector<std::string>& frames) {
    for (std::size_t i = 0; i < frames.size(); ++i) {
      pub.send(zmq::buffer(frames[i]),
               i + 1 < frames.size() ? zmq::send_flags::sndmore : zmq::send_flags::none);
    }
  }
  // Starts a trial and its first run of round 3 now; returns the start stamp.
  std::int64_t start_round3_run() {
    const auto t0 = raf::wall_ns();
    publish_clock("trial_started", t0);
    publish_clock("run_started", t0, 1, raf::test::kRound3Parts);
    return t0;
  }

  void publish_clock(const std::string& event, std::int64_t stamp_ns, int run = 0,
                     const std::string& parts = "", double run_time_s = 0,
                     std::int64_t mono_ns = 0) {
    raf::proto::ClockRun m;
    m.run_time_s = run_time_s;
    m.mono_ns = mono_ns;
    m.seq = ++clock_seq_;
    m.stamp_ns = stamp_ns;
    m.event = event;
    m.trial_id = 1;
    m.round = 3;
    m.run = run;
    if (!parts.empty()) m.draw = *raf::referee::parse_parts_spec(parts);
    raf::send_topic_message(clock_, raf::proto::ClockRun::kTopic, raf::proto::encode(m));
  }

  // Reads referee messages until a state matches; every message read is kept.
  std::optional<raf::proto::RefereeState> wait_state(
      const std::function<bool(const raf::proto::RefereeState&)>& match,
      std::chrono::milliseconds timeout = 5s) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      auto got = raf::recv_topic_message(sub_, 50ms);
      if (got.status != raf::RecvStatus::Ok) continue;
      if (got.message.topic == raf::proto::RefereeEvent::kTopic) {
        auto e = raf::proto::decode<raf::proto::RefereeEvent>(got.message.body);
        EXPECT_TRUE(e) << got.message.body;
        if (e) received_.events.push_back(*e);
        continue;
      }
      auto s = raf::proto::decode<raf::proto::RefereeState>(got.message.body);
      EXPECT_TRUE(s) << got.message.body;
      if (!s) continue;
      received_.states.push_back(*s);
      if (match(*s)) return *s;
    }
    return std::nullopt;
  }

  raf::Result<raf::proto::CommandReply> command(
      const std::string& name, const Json& args = {},
      const std::optional<raf::CurveClientOptions>& curve = {}) {
    raf::proto::CommandRequest r;
    r.id = "t-" + std::to_string(++cmd_seq_);
    r.command = name;
    r.args = args.is_object() ? args : Json::object();
    return raf::send_command(cmd_ep_, r, 2000ms, curve);
  }

  zmq::socket_t& det() { return det_; }
  zmq::socket_t& clock() { return clock_; }
  zmq::socket_t subscriber() {
    auto s = raf::make_socket(ctx_, zmq::socket_type::sub, raf::ZmqSettings{});
    s.set(zmq::sockopt::subscribe, "referee.");
    s.connect(pub_ep_);
    return s;
  }
  const std::string& cmd_ep() const { return cmd_ep_; }
  const std::filesystem::path& dir() const { return dir_.path(); }
  Received& received() { return received_; }
  std::string log() const {
    std::ifstream in(dir_.path() / "referee.log");
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

 private:
  zmq::socket_t xpub(const std::string& ep) {
    auto s = raf::make_socket(ctx_, zmq::socket_type::xpub, raf::ZmqSettings{});
    s.set(zmq::sockopt::xpub_verbose, 1);
    s.bind(ep);
    return s;
  }

  raf::test::TempDir dir_;
  std::vector<std::string> extra_;
  std::string det_ep_, clock_ep_, pub_ep_, cmd_ep_;
  zmq::context_t ctx_;
  zmq::socket_t det_, clock_, sub_;
  std::unique_ptr<Process> referee_;
  Received received_;
  std::uint64_t clock_seq_ = 0;
  int cmd_seq_ = 0;
};

// The parts as a comparable summary: id, type, state, points, arrival, zone.
std::string parts_summary(const raf::proto::RefereeState& s) {
  Json j = Json::array();
  for (const auto& p : s.parts) {
    j.push_back(
        {p.id, p.type, p.state, p.points, p.arrival_s ? *p.arrival_s : -1.0, p.zone.value_or("")});
  }
  return j.dump();
}

std::int64_t last_frame(const raf::proto::RefereeState& s) {
  return s.last_frame ? s.last_frame->frame : -1;
}

std::function<bool(const raf::proto::RefereeState&)> after_frame(std::int64_t frame) {
  return [frame](const auto& s) { return last_frame(s) >= frame; };
}

TEST(RefereeLive, Round3FromClockAndCameraScores8AndSurvivesKill9) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  const auto t0 = rig.start_round3_run();
  auto running = rig.wait_state([](const auto& s) { return s.run_active && s.parts.size() == 4; });
  ASSERT_TRUE(running) << rig.log();
  EXPECT_EQ(running->round, 3);
  EXPECT_EQ(running->trial_id, 1);

  Script script = fast_script(t0);
  raf::test::round3_first_half(script, kDelay);
  const std::size_t half = script.frames().size();
  raf::test::round3_second_half(script, kDelay);
  const auto& frames = script.frames();

  rig.publish_paced(frames, 0, half);
  auto mid = rig.wait_state(after_frame(frames[half - 1].frame));
  ASSERT_TRUE(mid) << rig.log();
  EXPECT_EQ(mid->score, 3);

  // kill -9, restart on the same journal: nothing that was published is lost.
  rig.kill9();
  rig.start();
  auto resumed = rig.wait_state([](const auto&) { return true; });
  ASSERT_TRUE(resumed) << rig.log();
  EXPECT_EQ(resumed->score, mid->score);
  EXPECT_EQ(resumed->journal_seq, mid->journal_seq);
  EXPECT_TRUE(resumed->run_active);
  EXPECT_EQ(parts_summary(*resumed), parts_summary(*mid));

  ASSERT_TRUE(rig.wait_subscribed(rig.det()));
  rig.publish_paced(frames, half, frames.size());
  auto done = rig.wait_state(after_frame(frames.back().frame));
  ASSERT_TRUE(done) << rig.log();
  EXPECT_EQ(done->score, 8);
  EXPECT_EQ(done->delivered, 4);
  for (const auto& p : done->parts) {
    EXPECT_EQ(p.state, "Done") << p.id;
    EXPECT_EQ(p.color, "White") << p.id;
    EXPECT_TRUE(p.arrival_s.has_value()) << p.id;
  }
  rig.publish_clock("run_stopped", frames.back().t_capture_ns + 1, 1);
  auto stopped = rig.wait_state([](const auto& s) { return !s.run_active; });
  ASSERT_TRUE(stopped);
  ASSERT_EQ(stopped->best_runs.size(), 1u);
  EXPECT_EQ(stopped->best_runs[0].score, 8);

  // Events carry increasing sequence numbers.
  const auto& events = rig.received().events;
  ASSERT_FALSE(events.empty());
  for (std::size_t i = 1; i < events.size(); ++i) {
    if (events[i].seq != 1) {  // 1: the restarted referee's first event
      EXPECT_GT(events[i].seq, events[i - 1].seq);
    }
  }
  EXPECT_EQ(rig.stop(), 0) << rig.log();  // SIGTERM: a clean exit

  auto history = raf::test::run_capture(raf::test::binary("services/referee/raf-referee") +
                                        " history --json --journal " +
                                        (rig.dir() / "referee.sqlite").string());
  ASSERT_EQ(history.exit_code, 0);
  auto h = Json::parse(history.out);
  EXPECT_EQ(h["best_per_round"][0]["score"], 8);
}

TEST(RefereeLive, ALateSubscriberGetsTheFullStateWithin1s) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  ASSERT_TRUE(rig.command("start_trial", {{"round", 3}}));
  auto run = rig.command("start_run", {{"parts", raf::test::kRound3Parts}});
  ASSERT_TRUE(run && run->ok) << (run ? run->error.value_or("") : run.error().message);
  std::this_thread::sleep_for(300ms);

  auto late = rig.subscriber();
  const auto t = std::chrono::steady_clock::now();
  std::optional<raf::proto::RefereeState> first;
  while (!first && std::chrono::steady_clock::now() - t < 2s) {
    auto got = raf::recv_topic_message(late, 20ms);
    if (got.status != raf::RecvStatus::Ok || got.message.topic != "referee.state") continue;
    auto s = raf::proto::decode<raf::proto::RefereeState>(got.message.body);
    if (s) first = *s;
  }
  const auto waited =
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t);
  ASSERT_TRUE(first);
  EXPECT_LT(waited.count(), 1000);
  EXPECT_TRUE(first->run_active);
  EXPECT_EQ(first->round, 3);
  ASSERT_EQ(first->parts.size(), 4u);
  EXPECT_EQ(first->parts[3].initial_type, "R");
}

TEST(RefereeLive, BadMessagesAndMalformedCommandsChangeNothing) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  ASSERT_TRUE(rig.command("start_trial", {{"round", 1}}));
  ASSERT_TRUE(rig.command("start_run", {{"parts", "40:B,41:B,42:B,43:B"}}));
  auto before = rig.command("status");
  ASSERT_TRUE(before && before->ok);

  rig.publish_raw(rig.det(), {"detections", "not json"});
  rig.publish_raw(rig.det(), {"detections", R"({"schema":"raf.clock.run/1","seq":1})"});
  rig.publish_raw(rig.det(), {"detections", "{}", "extra frame"});
  rig.publish_raw(rig.clock(), {"clock.run", R"({"schema":"raf.clock.run/1","seq":"x"})"});
  rig.publish_raw(rig.clock(), {"clock.run", std::string(3, '\0')});

  // Malformed commands straight on the socket: each gets an error reply.
  for (const std::string bytes : {"garbage", "{\"id\": 5}", "[]"}) {
    zmq::context_t ctx;
    auto dealer = raf::make_socket(ctx, zmq::socket_type::dealer, raf::ZmqSettings{});
    dealer.connect(rig.cmd_ep());
    dealer.send(zmq::buffer(bytes), zmq::send_flags::none);
    zmq::pollitem_t item{dealer.handle(), 0, ZMQ_POLLIN, 0};
    ASSERT_GT(zmq::poll(&item, 1, 2000ms), 0) << bytes;
    zmq::message_t m;
    ASSERT_TRUE(dealer.recv(m));
    auto reply = raf::proto::decode<raf::proto::CommandReply>(m.to_string());
    ASSERT_TRUE(reply) << m.to_string();
    EXPECT_FALSE(reply->ok);
    EXPECT_NE(reply->error.value_or("").find("malformed"), std::string::npos);
  }
  // Well-formed but wrong: error replies too.
  for (const auto& [name, args] :
       std::vector<std::pair<std::string, Json>>{{"score", {{"delta", 5}, {"reason", "x"}}},
                                                 {"score", {{"delta", 1}}},
                                                 {"score", {{"delta", "one"}, {"reason", "x"}}},
                                                 {"teleport", Json::object()},
                                                 {"start_run", {{"parts", "40:Q"}}}}) {
    auto r = rig.command(name, args);
    ASSERT_TRUE(r) << name;
    EXPECT_FALSE(r->ok) << name << " " << args.dump();
    EXPECT_TRUE(r->error.has_value());
  }
  // The bad publications are counted as the referee reads them: wait for that.
  auto counted = [&] {
    auto st = rig.command("status");
    return st && st->ok && st->result["bad_messages"].size() >= 3;
  };
  for (const auto t0 = std::chrono::steady_clock::now();
       !counted() && std::chrono::steady_clock::now() - t0 < 3s;) {
  }
  auto after = rig.command("status");
  ASSERT_TRUE(after && after->ok) << rig.log();
  EXPECT_EQ(after->result["journal_seq"], before->result["journal_seq"]);
  EXPECT_EQ(after->result["score"], 0);
  EXPECT_GE(after->result["bad_messages"].size(), 3u) << after->result["bad_messages"].dump();
  EXPECT_GE(after->result["commands"]["malformed"].get<int>(), 3);
  EXPECT_TRUE(rig.running());
}

TEST(RefereeLive, RafCtlScoresWithAReasonAndCurveRefusesAnUnknownKey) {
  raf::test::TempDir keys("referee-keys");
  const auto ctl = raf::test::binary("services/ctl/raf-ctl");
  for (const char* who : {"server", "operator", "stranger"}) {
    auto r = raf::test::run_capture(ctl + " keygen --out " + (keys.path() / who).string());
    ASSERT_EQ(r.exit_code, 0) << r.out;
  }
  const auto k = [&](const std::string& f) { return (keys.path() / f).string(); };
  Rig rig({"--curve-key", k("server.key"), "--allow", k("operator.pub")});
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  const std::string as_operator = ctl + " --to referee --referee " + rig.cmd_ep() + " --key " +
                                  k("operator.key") + " --referee-key " + k("server.pub");
  const std::string as_stranger = ctl + " --to referee --timeout-ms 700 --referee " + rig.cmd_ep() +
                                  " --key " + k("stranger.key") + " --referee-key " +
                                  k("server.pub");
  ASSERT_EQ(raf::test::run_capture(as_operator + " start-trial --round 2").exit_code, 0);
  ASSERT_EQ(
      raf::test::run_capture(as_operator + " start-run --parts 40:B,41:G,42:B,43:B").exit_code, 0);
  auto plus = raf::test::run_capture(as_operator + " score +1 --reason 'pushed by the judge'");
  ASSERT_EQ(plus.exit_code, 0) << plus.out;
  EXPECT_EQ(Json::parse(plus.out)["result"]["score"], 1);

  auto refused = raf::test::run_capture(as_stranger + " score +1 --reason sneaky");
  EXPECT_NE(refused.exit_code, 0);
  auto plain = raf::test::run_capture(ctl + " --to referee --timeout-ms 500 --referee " +
                                      rig.cmd_ep() + " score +1 --reason sneaky");
  EXPECT_NE(plain.exit_code, 0);
  auto bad = raf::test::run_capture(as_operator + " score +1");  // no reason: usage error
  EXPECT_NE(bad.exit_code, 0);

  auto minus = raf::test::run_capture(as_operator + " score -1 --reason 'correction'");
  ASSERT_EQ(minus.exit_code, 0) << minus.out;
  EXPECT_EQ(Json::parse(minus.out)["result"]["score"], 0);
  auto status = raf::test::run_capture(as_operator + " status");
  ASSERT_EQ(status.exit_code, 0) << status.out;
  auto s = Json::parse(status.out);
  EXPECT_EQ(s["result"]["manual_adjustment"], 0);
  EXPECT_GE(s["result"]["commands"]["denied"].get<int>(), 1);
}

TEST(RefereeLive, Kill9WhileFramesFlowLosesNothingPublished) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  const auto t0 = rig.start_round3_run();
  ASSERT_TRUE(rig.wait_state([](const auto& s) { return s.run_active; }));
  Script script = fast_script(t0);
  raf::test::round3_first_half(script, kDelay);
  raf::test::round3_second_half(script, kDelay);
  const auto& frames = script.frames();

  // Frames keep coming; the referee is killed somewhere in the middle.
  const std::size_t kill_at = frames.size() / 2 + 7;
  std::thread camera([&] { rig.publish_paced(frames, 0, kill_at); });
  std::optional<raf::proto::RefereeState> last_seen;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline) {
    auto s = rig.wait_state([](const auto&) { return true; }, 100ms);
    if (s) last_seen = s;
    if (s && last_frame(*s) >= frames[kill_at - 3].frame) break;
  }
  rig.kill9();  // while frames still come
  camera.join();
  ASSERT_TRUE(last_seen);
  while (auto s = rig.wait_state([](const auto&) { return true; }, 50ms)) last_seen = s;

  rig.start();
  auto resumed = rig.wait_state([](const auto&) { return true; });
  ASSERT_TRUE(resumed) << rig.log();
  // Everything published was journalled first: the restart is at or past it.
  EXPECT_GE(resumed->journal_seq, last_seen->journal_seq);
  EXPECT_GE(resumed->score, last_seen->score);
  EXPECT_GE(last_frame(*resumed), last_frame(*last_seen));

  // The camera goes on from where the referee is; the run ends at 8.
  ASSERT_TRUE(rig.wait_subscribed(rig.det()));
  const auto next = static_cast<std::size_t>(last_frame(*resumed) + 1);
  rig.publish_paced(frames, next, frames.size());
  auto done = rig.wait_state(after_frame(frames.back().frame));
  ASSERT_TRUE(done) << rig.log();
  EXPECT_EQ(done->score, 8);
}

TEST(RefereeLive, ARefereeStartedMidRunLearnsTheRunFromTheClockTicks) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  const auto now = raf::wall_ns();
  // No run_started seen: only a tick, 42 s into run 2 of trial 5.
  raf::proto::ClockRun tick;
  tick.seq = 1;
  tick.stamp_ns = now;
  tick.event = "tick";
  tick.trial_id = 5;
  tick.round = 2;
  tick.run = 2;
  tick.run_time_s = 42;
  tick.draw = *raf::referee::parse_parts_spec("40:B,41:G,42:B,43:B");
  raf::send_topic_message(rig.clock(), raf::proto::ClockRun::kTopic, raf::proto::encode(tick));
  // The run as of the tick: started 42 s before it.
  auto s = rig.wait_state([](const auto& s) { return s.run_active && s.run_time_s > 1; });
  ASSERT_TRUE(s) << rig.log();
  EXPECT_EQ(s->trial_id, 5);
  EXPECT_EQ(s->run, 2);
  EXPECT_EQ(s->round, 2);
  EXPECT_NEAR(s->run_time_s, 42, 0.5);
  EXPECT_EQ(s->parts.at(1).initial_type, "G");
}

// The live symptoms: one frame stamped 30 s ahead (an NTP step on the Pi) used
// to stop every later placement from scoring, in that trial, the next one and
// after a restart (the jump was journalled); a frame far in the future made
// run_time_s 7.4e9. Here the camera's clock is also an hour ahead.
TEST(RefereeLive, AFrameFromTheFutureStopsNoPlacementInThisTrialTheNextOrAfterARestart) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  constexpr std::int64_t kHour = 3'600'000'000'000;
  ASSERT_TRUE(rig.command("start_trial", {{"round", 3}}));
  ASSERT_TRUE(rig.command("start_run", {{"parts", raf::test::kRound3Parts}}));
  const auto mono0 = std::chrono::steady_clock::now();

  // Trial 1: the frames an hour ahead, one of them 30 s more, one 7.4e9 s
  // more (copies of the frame before, sent right after it).
  // (After the stream has settled: its first frames set the offset freely.)
  Script s1 = fast_script(raf::wall_ns() + kHour);
  s1.hold(1.5);
  const std::size_t k = s1.frames().size();
  s1.move(40, "out1").hold(1.5);
  auto frames = s1.frames();
  for (const std::int64_t ahead :
       {std::int64_t{7'400'000'000} * 1'000'000'000, std::int64_t{30'000'000'000}}) {
    auto bad = frames[k - 1];
    bad.t_capture_ns += ahead;
    bad.stamp_ns += ahead;
    frames.insert(frames.begin() + static_cast<std::ptrdiff_t>(k), bad);
  }
  rig.publish_paced(frames, 0, frames.size());
  const auto& after = frames;
  auto delivered = rig.wait_state(after_frame(after.back().frame));
  ASSERT_TRUE(delivered) << rig.log();
  EXPECT_EQ(delivered->score, 1) << parts_summary(*delivered);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - mono0).count();
  EXPECT_LE(delivered->run_time_s, elapsed + 0.1);
  EXPECT_GT(delivered->run_time_s, 0.5);
  ASSERT_EQ(delivered->cameras.size(), 1u);
  const auto& cam = delivered->cameras[0];
  EXPECT_EQ(cam.dropped_future, 2u);
  EXPECT_EQ(cam.offset_jumps, 0u);
  ASSERT_TRUE(cam.offset_s.has_value());
  EXPECT_NEAR(*cam.offset_s, 3600.0, 0.5);  // the camera's clock is an hour ahead of ours
  EXPECT_TRUE(cam.warning.has_value());
  const auto p40 = delivered->parts.at(0);
  ASSERT_TRUE(p40.arrival_s.has_value());
  EXPECT_LT(*p40.arrival_s, elapsed);

  // Trial 2: a green part at machine B scores at once.
  ASSERT_TRUE(rig.command("stop_run"));
  ASSERT_TRUE(rig.command("start_trial", {{"round", 3}}));
  ASSERT_TRUE(rig.command("start_run", {{"parts", raf::test::kRound3Parts}}));
  Script s2 = fast_script(raf::wall_ns() + kHour);
  s2.hold(0.3).move(41, "B1_in").hold(1.5);
  auto t2 = s2.frames();
  for (auto& f : t2) f.frame += 1000;
  rig.publish_paced(t2, 0, t2.size());
  auto placed = rig.wait_state(after_frame(t2.back().frame));
  ASSERT_TRUE(placed) << rig.log();
  EXPECT_EQ(placed->trial_id, 2);
  EXPECT_EQ(placed->score, 1) << parts_summary(*placed);

  // After kill -9 and a restart on the journal: the next placement scores too.
  rig.kill9();
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  Script s3 = fast_script(raf::wall_ns() + kHour);
  s3.hold(0.3).move(43, "A1_in").hold(1.5);
  auto t3 = s3.frames();
  for (auto& f : t3) f.frame += 2000;
  rig.publish_paced(t3, 0, t3.size());
  auto resumed = rig.wait_state(after_frame(t3.back().frame));
  ASSERT_TRUE(resumed) << rig.log();
  EXPECT_EQ(resumed->score, 2) << parts_summary(*resumed);
  EXPECT_LT(resumed->run_time_s, 60);
}

// A clock whose host's wall clock is an hour off and whose monotonic time
// has a base of its own: the referee's run starts and stops with the clock's
// run, its run time is the clock's, and an arrival is the clock's run time of
// the frame that delivered the part.
TEST(RefereeLive, TheClocksRunIsTheRunWhateverItsHostsClock) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  constexpr std::int64_t kHour = 3'600'000'000'000;
  const std::int64_t clock_mono0 = 987'654'000'000'000;  // another host's boot
  const auto start = std::chrono::steady_clock::now();
  auto clock_mono = [&] {
    return clock_mono0 + std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::steady_clock::now() - start)
                             .count();
  };
  auto clock_run_s = [&](std::int64_t run_start_mono) {
    return static_cast<double>(clock_mono() - run_start_mono) / 1e9;
  };
  const auto wall_off = raf::wall_ns() - kHour;
  rig.publish_clock("trial_started", wall_off, 0, "", 0, clock_mono());
  ASSERT_TRUE(rig.wait_state([](const auto& s) { return s.trial_active; })) << rig.log();
  const std::int64_t run_mono = clock_mono();
  rig.publish_clock("run_started", wall_off, 1, raf::test::kRound3Parts, 0, run_mono);
  ASSERT_TRUE(rig.wait_state([](const auto& s) { return s.run_active; })) << rig.log();

  // A camera an hour behind delivers part 40; the clock ticks meanwhile.
  Script script = fast_script(raf::wall_ns() - kHour);
  script.hold(0.3).move(40, "out1").hold(1.5);
  const auto& frames = script.frames();
  std::atomic<bool> ticking{true};
  std::thread ticks([&] {
    while (ticking) {
      std::this_thread::sleep_for(250ms);
      rig.publish_clock("tick", raf::wall_ns() - kHour, 1, raf::test::kRound3Parts,
                        clock_run_s(run_mono), clock_mono());
    }
  });
  // The frame that delivers is published when the clock's run time is ~T;
  // the arrival is that run time (within a frame).
  std::vector<double> published_at_run_s;
  {
    const auto paced_start = std::chrono::steady_clock::now();
    for (const auto& f : frames) {
      std::this_thread::sleep_until(paced_start +
                                    std::chrono::nanoseconds(static_cast<std::int64_t>(
                                        static_cast<double>(f.frame) * kFrameS * 1e9)));
      published_at_run_s.push_back(clock_run_s(run_mono));
      rig.publish_detections(f);
    }
  }
  auto done = rig.wait_state(after_frame(frames.back().frame));
  ticking = false;
  ticks.join();
  ASSERT_TRUE(done) << rig.log();
  EXPECT_EQ(done->score, 1);
  ASSERT_TRUE(done->parts.at(0).arrival_s.has_value());
  const double arrival = *done->parts.at(0).arrival_s;
  // The delivering frame is one of those published; its clock run time is
  // the arrival, within the frame period and the loopback latency.
  double nearest = 1e9;
  for (const double t : published_at_run_s) nearest = std::min(nearest, std::abs(t - arrival));
  EXPECT_LT(nearest, kFrameS + 0.02) << arrival;
  EXPECT_NEAR(done->run_time_s, clock_run_s(run_mono), 0.5);

  // The stop: the referee's run lasted exactly what the clock says.
  const double run_time = clock_run_s(run_mono);
  rig.publish_clock("run_stopped", wall_off, 1, "", run_time, clock_mono());
  auto stopped = rig.wait_state([](const auto& s) { return !s.run_active; });
  ASSERT_TRUE(stopped) << rig.log();
  ASSERT_EQ(stopped->best_runs.size(), 1u);
  EXPECT_NEAR(stopped->best_runs[0].time_s, run_time, 1e-6);
  EXPECT_NEAR(stopped->run_time_s, run_time, 1e-6);
}

// A tick that says the run is much older than the referee thinks (the
// referee came back after a reboot, say): the referee follows the clock.
TEST(RefereeLive, TheRunTimeFollowsTheClocksTicks) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  const std::int64_t mono0 = 5'000'000'000'000;
  const auto start = std::chrono::steady_clock::now();
  auto mono = [&] {
    return mono0 + std::chrono::duration_cast<std::chrono::nanoseconds>(
                       std::chrono::steady_clock::now() - start)
                       .count();
  };
  rig.publish_clock("trial_started", 1, 0, "", 0, mono());
  rig.publish_clock("run_started", 1, 1, raf::test::kRound3Parts, 0, mono());
  ASSERT_TRUE(rig.wait_state([](const auto& s) { return s.run_active; })) << rig.log();
  std::this_thread::sleep_for(200ms);
  rig.publish_clock("tick", 1, 1, raf::test::kRound3Parts, 20.0, mono());
  auto s = rig.wait_state([](const auto& s) { return s.run_time_s > 10; });
  ASSERT_TRUE(s) << rig.log();
  EXPECT_NEAR(s->run_time_s, 20.0, 0.2);
  bool followed = false;
  for (const auto& e : rig.received().events) followed = followed || e.type == "run_time_followed";
  EXPECT_TRUE(followed);
}

}  // namespace

namespace {

// `clients` DEALER sockets that send `status` without waiting for replies,
// for `seconds` or `max_each` requests each (the flood is bounded).
int flood_status(const std::string& endpoint, int clients, double seconds, int max_each) {
  std::atomic<int> sent{0};
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      zmq::context_t ctx(1);
      zmq::socket_t s(ctx, zmq::socket_type::dealer);
      s.set(zmq::sockopt::linger, 0);
      s.connect(endpoint);
      raf::proto::CommandRequest r;
      r.command = "status";
      r.stamp_ns = 1;
      const auto start = std::chrono::steady_clock::now();
      for (int i = 0; i < max_each && std::chrono::steady_clock::now() - start <
                                          std::chrono::duration<double>(seconds);
           ++i) {
        r.seq = static_cast<std::uint64_t>(i + 1);
        r.id = "flood" + std::to_string(c) + "-" + std::to_string(i);
        if (s.send(zmq::buffer(raf::proto::encode(r)), zmq::send_flags::dontwait)) ++sent;
        zmq::message_t reply;
        while (s.recv(reply, zmq::recv_flags::dontwait)) {
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  return sent.load();
}

}  // namespace

TEST(RefereeLive, ACommandFloodLeavesTheStatePublishingAndTheCameraTheirShare) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  const auto t0 = rig.start_round3_run();
  ASSERT_TRUE(rig.wait_state([](const auto& s) { return s.run_active; }));
  Script script(t0, raf::test::kStartSlots);
  script.hold(0.1);

  std::atomic<int> flooded{0};
  std::thread flood([&] { flooded = flood_status(rig.cmd_ep(), 2, 4.0, 400000); });
  std::this_thread::sleep_for(500ms);
  // A frame every 100 ms while the flood runs: each must reach referee.state.
  const auto from = std::chrono::steady_clock::now();
  int frames = 0, seen = 0;
  while (std::chrono::steady_clock::now() - from < 3s) {
    auto d = script.frames().front();
    d.t_capture_ns = raf::wall_ns();
    d.seq = static_cast<std::uint64_t>(++frames);
    d.frame += frames;  // the state names the last frame it took
    d.stamp_ns = d.t_capture_ns;
    rig.publish_detections(d);
    if (rig.wait_state(after_frame(d.frame), 400ms)) ++seen;
  }
  flood.join();
  std::printf("command flood: %d requests; %d of %d frames reached referee.state\n", flooded.load(),
              seen, frames);
  EXPECT_GT(flooded.load(), 2000) << "the flood did not flood";
  EXPECT_GE(seen, 0.9 * frames);
  EXPECT_TRUE(rig.running()) << rig.log();
}

// Integers out of range are refused by name, never wrapped (a delta of
// 4294967297 counted as +1, part 2^32 + 41 aliased part 41), and a draw of
// more than 16 parts is refused where it arrives: referee.state could not
// carry it, and the clock and the web view would drop every state after it.
TEST(RefereeLive, OutOfRangeIntegersAndOversizedDrawsAreRefusedAndChangeNothing) {
  Rig rig;
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  ASSERT_TRUE(rig.command("start_trial", {{"round", 3}}));
  Json many = Json::array();
  std::string many_spec;
  for (int i = 0; i < 20; ++i) {
    many.push_back({{"slot", i + 1}, {"id", 40 + i}, {"type", "B"}});
    many_spec += (i ? "," : "") + std::to_string(40 + i) + ":B";
  }
  const Json aliased = Json::array({{{"slot", 1}, {"id", 4294967296LL + 41}, {"type", "G"}}});
  struct Case {
    std::string command;
    Json args;
    std::string says;
  };
  for (const Case& c : std::vector<Case>{
           {"start_run", {{"parts", many}}, "at most 16 parts, got 20"},
           {"start_run", {{"parts", many_spec}}, "at most 16 parts, got 20"},
           {"start_run", {{"parts", aliased}}, "parts[0].id must be an integer"},
           {"start_run", {{"parts", "40:B"}, {"round", 4294967299LL}}, "round must be an integer"},
           {"score", {{"delta", 4294967297LL}, {"reason", "wrap"}}, "delta must be an integer"},
           {"set_round", {{"round", 4294967299LL}}, "round must be an integer"},
           {"start_trial",
            {{"trial_id", std::numeric_limits<std::int64_t>::max()}},
            "trial_id must be an integer"},
       }) {
    auto r = rig.command(c.command, c.args);
    ASSERT_TRUE(r) << c.command;
    EXPECT_FALSE(r->ok) << c.command << " " << c.args.dump();
    EXPECT_NE(r->error.value_or("").find(c.says), std::string::npos)
        << c.command << " -> " << r->error.value_or("");
  }
  auto status = rig.command("status");
  ASSERT_TRUE(status && status->ok);
  EXPECT_EQ(status->result["score"], 0);
  EXPECT_FALSE(status->result["run_active"].get<bool>());
  // Sixteen parts is the limit, and such a state still decodes everywhere.
  Json sixteen = many;
  while (sixteen.size() > 16) sixteen.erase(sixteen.size() - 1);
  auto run = rig.command("start_run", {{"parts", sixteen}});
  ASSERT_TRUE(run && run->ok) << (run ? run->error.value_or("") : run.error().message);
  auto state = rig.wait_state([](const auto& s) { return s.run_active && s.parts.size() == 16; });
  EXPECT_TRUE(state) << rig.log();
}

// A 0-byte journal (a wrong path, a disk that was wiped) used to start a
// fresh match without a word: it is refused, and --new-journal starts anew
// keeping the old file beside.
TEST(RefereeLive, AnEmptyJournalIsRefusedAndNewJournalStartsANewOne) {
  raf::test::TempDir dir("referee-empty-journal");
  const auto journal = dir.path() / "referee.sqlite";
  std::ofstream(journal).close();
  const auto refused = raf::test::run_capture(
      "timeout 20 " + raf::test::binary("services/referee/raf-referee") + " --journal " +
      journal.string() + " --pub tcp://127.0.0.1:0 --cmd tcp://127.0.0.1:0 --insecure 2>&1");
  EXPECT_EQ(refused.exit_code, 1) << refused.out;
  EXPECT_NE(refused.out.find("is empty (0 bytes)"), std::string::npos) << refused.out;
  EXPECT_NE(refused.out.find("--new-journal"), std::string::npos) << refused.out;

  Rig rig({"--new-journal"});
  std::ofstream(rig.dir() / "referee.sqlite").close();
  rig.start();
  ASSERT_TRUE(rig.wait_ready()) << rig.log();
  auto status = rig.command("status");
  ASSERT_TRUE(status && status->ok);
  EXPECT_NE(status->result.value("journal_repair", "").find("kept as"), std::string::npos)
      << status->result.dump();
  ASSERT_TRUE(rig.command("start_trial", {{"round", 1}}));
  auto again = rig.command("status");
  ASSERT_TRUE(again && again->ok);
  EXPECT_TRUE(again->result["trial_active"].get<bool>());
}

// A wrong type in services.json aborted the referee (SIGABRT, no key named);
// nonsense was clamped or accepted. Both are usage errors now: exit code 2
// and the key in the message.
TEST(RefereeLive, ABadConfigValueExitsWithCode2NamingTheKey) {
  struct Case {
    std::string file, section, key;
    Json value;
    std::string says;
  };
  for (const Case& c : std::vector<Case>{
           {"services.json", "referee", "state_republish_s", "1",
            "referee.state_republish_s: expected a number, got string"},
           {"services.json", "referee", "state_republish_s", 1e308,
            "referee.state_republish_s: must be 0.1..1"},
           {"services.json", "referee", "journal", 5, "referee.journal: expected a string"},
           {"services.json", "zmq", "max_message_bytes", "8M",
            "zmq.max_message_bytes: expected an integer, got string"},
           {"services.json", "zmq", "sndhwm", 4294967297LL, "zmq.sndhwm: must be 1..1000000"},
           {"rules.json", "", "trial_duration_s", 1e308, "trial_duration_s: must be 1..86400"},
           {"rules.json", "", "machine_processing_delay_s", "30",
            "machine_processing_delay_s: expected a number"},
       }) {
    raf::test::TempDir dir("referee-config");
    std::filesystem::copy(std::filesystem::path(RAF_SOURCE_DIR) / "config", dir.path(),
                          std::filesystem::copy_options::recursive);
    const auto file = dir.path() / c.file;
    Json doc = *raf::load_json_file(file);
    (c.section.empty() ? doc : doc[c.section])[c.key] = c.value;
    std::ofstream(file) << doc.dump(1);
    const auto out = raf::test::run_capture(
        "timeout 20 " + raf::test::binary("services/referee/raf-referee") + " --config " +
        dir.path().string() + " --journal " + (dir.path() / "j.sqlite").string() +
        " --pub tcp://127.0.0.1:0 --cmd tcp://127.0.0.1:0 2>&1");
    EXPECT_EQ(out.exit_code, 2) << c.key << ": " << out.out;
    EXPECT_NE(out.out.find(c.says), std::string::npos) << c.key << ": " << out.out;
  }
}
