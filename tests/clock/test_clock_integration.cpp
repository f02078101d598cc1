// raf-clock and raf-clock-display as real processes on loopback: socat as a
// foreign robot client, the command socket, a display started mid-run, 30 %
// of the datagrams lost on purpose, kill -9 and a restart, the run-start
// spacing, malformed commands. Every port is a fresh free one.
#include <gtest/gtest.h>

#include <limits>
#include <mutex>
#include <regex>
#include <zmq.hpp>

#include "harness.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/referee.hpp"
#include "raf/zmq_util.hpp"

using namespace clock_test;
using raf::proto::CommandReply;

namespace {

// A referee stand-in on the referee's PUB endpoint: publishes the given state
// ten times a second (the real referee's contract: full state on change and
// at least once a second).
class FakeReferee {
 public:
  explicit FakeReferee(const std::string& endpoint)
      : ctx_(1), pub_(ctx_, zmq::socket_type::pub), thread_([this, endpoint] {
          pub_.set(zmq::sockopt::linger, 0);
          pub_.bind(endpoint);
          std::uint64_t seq = 0;
          while (!stop_) {
            {
              std::lock_guard<std::mutex> lock(m_);
              if (state_) {
                state_->seq = ++seq;
                state_->stamp_ns = 1;
                raf::send_topic_message(pub_, raf::proto::RefereeState::kTopic,
                                        raf::proto::encode(*state_));
              }
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
          }
        }) {}
  ~FakeReferee() {
    stop_ = true;
    thread_.join();
  }
  void set(const raf::proto::RefereeState& s) {
    std::lock_guard<std::mutex> lock(m_);
    state_ = s;
  }

 private:
  zmq::context_t ctx_;
  zmq::socket_t pub_;
  std::mutex m_;
  std::optional<raf::proto::RefereeState> state_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

raf::proto::PartState part(int id, const std::string& type, const std::string& color,
                           const std::string& state, const std::string& zone,
                           std::optional<double> arrival = std::nullopt) {
  raf::proto::PartState p;
  p.id = id;
  p.initial_type = p.type = type;
  p.color = color;
  p.state = state;
  p.zone = zone;
  p.arrival_s = arrival;
  return p;
}

// The clock process of one test, ready when its command socket answers.
struct ClockUnderTest {
  TestRig& setup;
  std::unique_ptr<Process> proc;

  explicit ClockUnderTest(TestRig& s, std::vector<std::string> extra = {}) : setup(s) {
    start(extra);
  }

  void start(std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {bin("raf-clock"), "--config", setup.config().string(),
                                     "--seed", "11"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    proc = std::make_unique<Process>(argv, setup.dir / "clock.log");
    const bool up = eventually([&] { return command(setup.cmd_endpoint(), "status").ok(); }, 10);
    EXPECT_TRUE(up) << "raf-clock did not answer status:\n" << proc->log();
  }
  CommandReply ok(const std::string& name, const Json& args = Json::object()) {
    auto r = command(setup.cmd_endpoint(), name, args);
    EXPECT_TRUE(r) << name << ": " << (r ? "" : r.error().message);
    if (!r) return {};
    EXPECT_TRUE(r->ok) << name << ": " << r->error.value_or("");
    return *r;
  }
  CommandReply refused(const std::string& name, const Json& args = Json::object()) {
    auto r = command(setup.cmd_endpoint(), name, args);
    EXPECT_TRUE(r) << name << ": " << (r ? "" : r.error().message);
    if (!r) return {};
    EXPECT_FALSE(r->ok) << name << " should have been refused";
    return *r;
  }
  Json status() { return ok("status").result; }
};

std::vector<std::string> display_args(const TestRig& s, std::uint16_t port,
                                      std::vector<std::string> extra) {
  std::vector<std::string> a = {bin("raf-clock-display"), "--config", s.config().string(), "--port",
                                std::to_string(port)};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

}  // namespace

TEST(ClockProcess, SocatGetsTheRulesAnswers) {
  TestRig setup("socat");
  ClockUnderTest clock(setup);
  const auto port = setup.robot_port;
  // Before the run: PING still answers (a liveness check), everything else STOP.
  EXPECT_EQ(socat_ask(port, "PING"), "PONG");
  EXPECT_EQ(socat_ask(port, "IWP"), "STOP");
  EXPECT_EQ(socat_ask(port, "CTL"), "STOP");
  EXPECT_EQ(socat_ask(port, "HELLO"), "ERR");
  EXPECT_EQ(socat_ask(port, std::string(300, 'A')), "ERR");  // oversized: an answer, no crash
  {
    // The largest datagram UDP can carry, larger than the clock's receive buffer.
    auto client = raf::UdpSocket::bind("127.0.0.1", 0).value();
    ASSERT_TRUE(client.send_to({"127.0.0.1", port}, std::string(65000, 'I')));
    auto answer = client.receive(std::chrono::milliseconds(2000));
    ASSERT_TRUE(answer);
    EXPECT_EQ(answer->data, "ERR");
  }

  clock.ok("start_trial");
  CommandReply run = clock.ok("start_run");
  const std::string incoming = run.result.value("incoming", "");
  EXPECT_EQ(incoming, "BBBB");  // round 1: all final
  EXPECT_EQ(socat_ask(port, "IWP"), incoming);
  EXPECT_EQ(socat_ask(port, "IWP\n"), incoming);  // socat/netcat style newline
  EXPECT_EQ(socat_ask(port, "PING"), "PONG");
  const std::string ctl = socat_ask(port, "CTL");
  ASSERT_TRUE(std::regex_match(ctl, std::regex("T[0-9]{3}"))) << ctl;
  const int left = std::stoi(ctl.substr(1));
  EXPECT_GE(left, 590);
  EXPECT_LE(left, 600);
  EXPECT_EQ(socat_ask(port, "OWP"), "XXXX");  // no referee yet: nothing delivered
  EXPECT_EQ(socat_ask(port, "xyz"), "ERR");
  EXPECT_EQ(clock.status()["robot"]["errors"], 4);
  EXPECT_TRUE(clock.proc->running());
  EXPECT_LT(stop_seconds(*clock.proc), 1.0);
}

TEST(ClockProcess, LivePartsFromTheRefereeAnswerOwpMapMbp) {
  TestRig setup("live");
  FakeReferee referee(setup.referee_endpoint());
  ClockUnderTest clock(setup);
  clock.ok("set_round", {{"round", 3}});
  Json trial = clock.ok("start_trial").result;
  Json run = clock.ok("start_run").result;
  const std::string incoming = run["incoming"];
  EXPECT_EQ(incoming.size(), 4u);
  EXPECT_NE(incoming.find('R'), std::string::npos);  // round 3: raw and intermediate too
  EXPECT_NE(incoming.find('G'), std::string::npos);
  raf::proto::RefereeState r;
  r.trial_id = run["trial_id"];
  r.run = run["run"];
  r.round = 3;
  r.trial_active = r.run_active = true;
  r.score = 4;
  r.parts = {
      part(40, "B", "White", "Done", "out2", 41.2), part(41, "G", "Green", "OnField", "A1_out"),
      part(42, "R", "Red", "OnProcess", "A2_in"), part(43, "G", "Green", "OnField", "B1_in")};
  referee.set(r);
  ASSERT_TRUE(eventually([&] { return socat_ask(setup.robot_port, "OWP") == "XBXX"; }, 5))
      << clock.proc->log();
  EXPECT_EQ(socat_ask(setup.robot_port, "MAP"), "XGRX");
  EXPECT_EQ(socat_ask(setup.robot_port, "MBP"), "GXXX");
  EXPECT_EQ(socat_ask(setup.robot_port, "IWP"), incoming);  // the draw, for the whole run
  Json st = clock.status();
  EXPECT_EQ(st["referee"]["describes_this_run"], true);
  EXPECT_EQ(st["referee"]["score"], 4);
}

TEST(ClockProcess, MalformedAndUnknownCommandsAreRefusedAndChangeNothing) {
  TestRig setup("commands");
  ClockUnderTest clock(setup);
  const Json before = clock.status();

  // Not JSON at all, straight onto the socket.
  zmq::context_t ctx(1);
  zmq::socket_t dealer(ctx, zmq::socket_type::dealer);
  dealer.set(zmq::sockopt::linger, 0);
  dealer.connect(setup.cmd_endpoint());
  dealer.send(zmq::str_buffer("{not json"), zmq::send_flags::none);
  zmq::pollitem_t item{dealer.handle(), 0, ZMQ_POLLIN, 0};
  ASSERT_GT(zmq::poll(&item, 1, std::chrono::milliseconds(3000)), 0);
  zmq::message_t msg;
  ASSERT_TRUE(dealer.recv(msg));
  auto reply = raf::proto::decode<raf::proto::CommandReply>(msg.to_string());
  ASSERT_TRUE(reply) << msg.to_string();
  EXPECT_FALSE(reply->ok);
  EXPECT_NE(reply->error->find("malformed request"), std::string::npos);

  struct Case {
    std::string command;
    Json args;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"launch_rockets", Json::object(), "unknown command 'launch_rockets'"},
      {"start_trial", {{"force", true}}, "unknown argument 'force' for start_trial"},
      {"start_trial", {{"round", "x"}}, "start_trial: args.round must be an integer"},
      {"start_trial", {{"round", 7}}, "round 7 does not exist"},
      {"set_round", Json::object(), "set_round needs args.round"},
      {"set_round", {{"round", "two"}}, "set_round: args.round must be an integer"},
      // Out of range is an error, never a wrap: 4294967299 is not round 3.
      {"set_round", {{"round", 4294967299LL}}, "args.round must be an integer in 1..1000"},
      {"start_trial", {{"round", 4294967299LL}}, "args.round must be an integer in 1..1000"},
      {"start_trial",
       {{"trial_id", std::numeric_limits<std::int64_t>::max()}},
       "args.trial_id must be an integer in 1..9007199254740991"},
      {"start_trial",
       {{"trial_id", std::numeric_limits<std::uint64_t>::max()}},
       "args.trial_id must be an integer"},
      {"start_trial", {{"trial_id", 1.5}}, "args.trial_id must be an integer"},
      {"set_round", {{"round", 9}}, "round 9 does not exist"},
      {"set_round", {{"round", 2}, {"extra", 1}}, "unknown argument 'extra'"},
      {"start_run", Json::object(), "no trial is running"},
      {"stop_trial", Json::object(), "no trial is running"},
  };
  for (const auto& c : cases) {
    CommandReply r = clock.refused(c.command, c.args);
    ASSERT_TRUE(r.error) << c.command;
    EXPECT_NE(r.error->find(c.expected), std::string::npos) << c.command << ": " << *r.error;
  }
  Json after = clock.status();
  for (const char* k : {"trial_id", "round", "run", "trial_active", "run_active"})
    EXPECT_EQ(after[k], before[k]) << k;
  EXPECT_TRUE(clock.proc->running());
}

// The last trial id a browser shows exactly is accepted; the next one
// without an id is refused (it used to wrap to -2^63 after INT64_MAX).
TEST(ClockProcess, TrialIdsStopAtTheLargestExactOneInsteadOfWrapping) {
  TestRig setup("trialids");
  ClockUnderTest clock(setup);
  const std::int64_t last = (std::int64_t{1} << 53) - 1;
  EXPECT_EQ(clock.ok("start_trial", {{"trial_id", last}}).result["trial_id"], last);
  clock.ok("stop_trial");
  CommandReply r = clock.refused("start_trial");
  ASSERT_TRUE(r.error);
  EXPECT_NE(r.error->find("trial ids are used up"), std::string::npos) << *r.error;
  EXPECT_EQ(clock.status()["trial_id"], last);
}

// A wrong type in the config aborted the clock (SIGABRT, no key named); it
// is a usage error now: exit code 2 and the key in the message.
TEST(ClockProcess, ABadConfigValueExitsWithCode2NamingTheKey) {
  struct Case {
    std::string file, section, key;
    Json value;
    std::string says;
  };
  for (const Case& c : std::vector<Case>{
           {"services.json", "zmq", "max_message_bytes", "8M",
            "zmq.max_message_bytes: expected an integer, got string"},
           {"services.json", "zmq", "rcvhwm", -1, "zmq.rcvhwm: must be 1..1000000"},
           {"services.json", "clock", "draw_seed", "1", "clock.draw_seed"},
           {"rules.json", "robot_protocol", "port", 70000, "robot_protocol.port: not a UDP port"},
       }) {
    TestRig setup("badconfig");
    const auto file = setup.config() / c.file;
    Json doc = raf::load_json_file(file).value();
    doc[c.section][c.key] = c.value;
    std::ofstream(file) << doc.dump(1);
    const std::string out = shell("timeout 20 " + bin("raf-clock") + " --config " +
                                  setup.config().string() + " 2>&1; echo \"exit=$?\"");
    EXPECT_NE(out.find("exit=2"), std::string::npos) << c.key << ": " << out;
    EXPECT_NE(out.find(c.says), std::string::npos) << c.key << ": " << out;
  }
}

// The process refuses a start inside the shipped 60 s; both sides of a
// spacing, to the millisecond, are test_clock_service's (in-process, its own
// time driven by the test).
TEST(ClockProcess, RunStartSpacingIsEnforcedInRoundsTwoAndThree) {
  TestRig setup("spacing");
  ClockUnderTest clock(setup);
  clock.ok("set_round", {{"round", 2}});
  clock.ok("start_trial");
  clock.ok("start_run");
  clock.ok("stop_run");
  CommandReply r = clock.refused("start_run");
  ASSERT_TRUE(r.error);
  EXPECT_NE(r.error->find("round 2 needs 60.0 s between run starts"), std::string::npos)
      << *r.error;
  EXPECT_EQ(clock.status()["run"], 1);
}

TEST(ClockProcess, ADisplayStartedMidRunShowsTheFullStateWithinOneSecond) {
  TestRig setup("midrun");
  FakeReferee referee(setup.referee_endpoint());
  ClockUnderTest clock(setup);
  clock.ok("start_trial");
  Json run = clock.ok("start_run").result;
  raf::proto::RefereeState r;
  r.trial_id = run["trial_id"];
  r.run = run["run"];
  r.score = 2;
  r.parts = {part(40, "B", "White", "Done", "out1", 12.3), part(41, "B", "Blue", "OnField", ""),
             part(42, "B", "Blue", "OnField", ""), part(43, "B", "White", "Done", "out4", 20.0)};
  referee.set(r);
  ASSERT_TRUE(
      eventually([&] { return clock.status()["referee"]["describes_this_run"] == true; }, 5));

  // A late subscriber of clock.run learns the run and the draw from the next tick.
  zmq::context_t ctx(1);
  zmq::socket_t sub(ctx, zmq::socket_type::sub);
  sub.set(zmq::sockopt::linger, 0);
  sub.set(zmq::sockopt::subscribe, "clock.run");
  sub.connect(setup.pub_endpoint());
  const auto sub_start = Clock::now();
  std::optional<raf::proto::ClockRun> tick;
  while (!tick && seconds_since(sub_start) < 3) {
    auto got = raf::recv_topic_message(sub, std::chrono::milliseconds(100));
    if (got.status != raf::RecvStatus::Ok) continue;
    auto d = raf::proto::decode<raf::proto::ClockRun>(got.message.body);
    ASSERT_TRUE(d) << got.message.body;
    tick = *d;
  }
  ASSERT_TRUE(tick);
  EXPECT_LT(seconds_since(sub_start), 1.5);  // ticks come every second (+ connect time)
  EXPECT_EQ(tick->run, 1);
  EXPECT_EQ(tick->draw.size(), 4u);

  const auto t0 = Clock::now();
  const std::string out = shell([&] {
    std::string cmd;
    for (const auto& a : display_args(setup, setup.display_port, {"--once", "--timeout", "3"}))
      cmd += "'" + a + "' ";
    return cmd;
  }());
  const double took = seconds_since(t0);
  EXPECT_LT(took, 1.0) << out;
  std::vector<std::string> lines;
  std::stringstream ss(out);
  for (std::string l; std::getline(ss, l);) lines.push_back(l);
  EXPECT_EQ(field(lines, "signal"), "ok") << out;
  EXPECT_EQ(field(lines, "run"), "1");
  EXPECT_EQ(field(lines, "run_active"), "yes");
  EXPECT_EQ(field(lines, "incoming"), "BBBB");
  EXPECT_EQ(field(lines, "score"), "2");
  EXPECT_EQ(field(lines, "part 40"), "White Done 12.3");
  EXPECT_EQ(field(lines, "part 43"), "White Done 20.0");
  EXPECT_EQ(field(lines, "part 41"), "Blue OnField -");
  const double left = std::stod(field(lines, "time_left_s"));
  const double truth = clock.status()["trial_left_s"];
  EXPECT_NEAR(left, truth, 0.5);
}

TEST(ClockProcess, WithThirtyPercentOfTheDatagramsLostTheDisplayStaysRight) {
  TestRig setup("lossy");
  const std::uint16_t relay_port = free_port(SOCK_DGRAM);
  setup.patch(relay_port);  // clock -> relay (loses 30 %) -> display
  LossyRelay relay(relay_port, setup.display_port, 0.30, 2026);
  ClockUnderTest clock(setup);
  PipedProcess display(
      display_args(setup, setup.display_port, {"--plain", "--interval-ms", "100"}));

  Json trial = clock.ok("start_trial").result;
  const auto trial_t = Clock::now();
  const double left0 = trial["trial_left_s"];
  clock.ok("start_run");

  // Over 3 s: every block has the signal and the time left within 0.3 s.
  int blocks = 0;
  double worst = 0;
  const auto watch = Clock::now();
  const int seen_at_watch = relay.seen();
  while (seconds_since(watch) < 3.0) {
    auto b = read_block(display, 1.0);
    ASSERT_TRUE(b);
    // Blocks before the first datagram of the run (or before any) do not count.
    if (field(*b, "run_active") != "yes") continue;
    const double shown = std::stod(field(*b, "time_left_s"));
    const double truth = left0 - seconds_since(trial_t);
    ++blocks;
    EXPECT_EQ(field(*b, "signal"), "ok");
    worst = std::max(worst, std::abs(shown - truth));
  }
  // The display prints every 100 ms; a starved machine (the suite runs two
  // tests at once) may print fewer: a third of them proves it kept showing.
  EXPECT_GE(blocks, 10);
  // The clock sent at >= 10 Hz meanwhile (the relay saw every datagram before losing some).
  const double rate = (relay.seen() - seen_at_watch) / seconds_since(watch);
  EXPECT_GE(rate, 9.5) << relay.seen() - seen_at_watch << " datagrams";
  EXPECT_LT(worst, 0.5) << "display time left off by up to " << worst << " s";

  // A change reaches the display within 1 s despite the loss.
  struct Step {
    const char* command;
    const char* run_active;
    const char* run;
  };
  for (const Step& step : std::vector<Step>{
           {"stop_run", "no", "1"}, {"start_run", "yes", "2"}, {"stop_run", "no", "2"}}) {
    clock.ok(step.command);
    const auto t = Clock::now();
    bool seen = false;
    while (!seen && seconds_since(t) < 1.0) {
      auto b = read_block(display, 1.0);
      ASSERT_TRUE(b);
      seen = field(*b, "run_active") == step.run_active && field(*b, "run") == step.run;
    }
    EXPECT_TRUE(seen) << step.command << " (run " << step.run << ") not shown within 1 s";
  }
  // The relay really lost about 30 % (its seeded draw, over ~40 datagrams).
  const double lost = 1.0 - static_cast<double>(relay.passed()) / relay.seen();
  EXPECT_GT(lost, 0.15) << relay.passed() << " of " << relay.seen();
  EXPECT_LT(lost, 0.45) << relay.passed() << " of " << relay.seen();
}

TEST(ClockProcess, KillNineAndARestartKeepTheRunsTime) {
  TestRig setup("kill9");
  ClockUnderTest clock(setup);
  clock.ok("set_round", {{"round", 3}});
  clock.ok("start_trial");
  Json run = clock.ok("start_run").result;
  const auto run_t = Clock::now();
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  clock.proc->stop(SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(800));  // down: the time runs on
  clock.start();
  Json st = clock.status();
  const double truth = seconds_since(run_t);
  EXPECT_EQ(st["run_active"], true);
  EXPECT_EQ(st["trial_active"], true);
  EXPECT_EQ(st["run"], run["run"]);
  EXPECT_EQ(st["round"], 3);
  EXPECT_EQ(st["incoming"], run["incoming"]);  // the same draw, not a redraw
  EXPECT_GT(truth, 2.0);                       // the 0.8 s down counted, not only the 1.2 s up
  EXPECT_NEAR(st["run_time_s"].get<double>(), truth, 0.4);
  EXPECT_NEAR(st["trial_left_s"].get<double>(), 600 - truth, 0.5);
  EXPECT_EQ(socat_ask(setup.robot_port, "IWP"), run["incoming"].get<std::string>());
  EXPECT_NE(clock.proc->log().find("resumed from journal"), std::string::npos);
  // The spacing survives the restart too: round 3 still needs 60 s.
  clock.ok("stop_run");
  EXPECT_TRUE(clock.refused("start_run").error);
}

TEST(ClockProcess, TheTerminalDisplayUnderTmux) {
  TestRig setup("tmux");
  ClockUnderTest clock(setup);
  clock.ok("start_trial");
  clock.ok("start_run");
  const std::string sock = "raf_clock_" + std::to_string(::getpid());
  std::string cmd;
  for (const auto& a : display_args(setup, setup.display_port, {})) cmd += "'" + a + "' ";
  shell("tmux -L " + sock + " new-session -d -s disp -x 100 -y 30 \"" + cmd + "\"");
  struct Cleanup {
    std::string sock;
    ~Cleanup() { shell("tmux -L " + sock + " kill-server 2>/dev/null"); }
  } cleanup{sock};
  auto capture = [&] { return shell("tmux -L " + sock + " capture-pane -p -t disp"); };
  ASSERT_TRUE(eventually([&] { return capture().find("ROUND 1") != std::string::npos; }, 3))
      << capture();
  const std::string screen = capture();
  EXPECT_NE(screen.find("RUN 1"), std::string::npos) << screen;
  EXPECT_NE(screen.find("INCOMING BBBB"), std::string::npos) << screen;
  EXPECT_NE(screen.find("RUN ACTIVE"), std::string::npos) << screen;
  EXPECT_NE(screen.find(" ### "), std::string::npos) << screen;  // the large digits
  EXPECT_NE(screen.find("Blue"), std::string::npos) << screen;   // the parts grid
  EXPECT_EQ(screen.find("NO SIGNAL"), std::string::npos) << screen;
  clock.proc->stop(SIGKILL);
  ASSERT_TRUE(eventually([&] { return capture().find("NO SIGNAL") != std::string::npos; }, 3.5))
      << capture();
}

TEST(ClockProcess, StartsWithNoArgumentsOnTheShippedConfig) {
  // The shipped ports: skip rather than fight another process that holds one.
  auto probe = raf::UdpSocket::bind("0.0.0.0", 44832);
  if (!probe) GTEST_SKIP() << "port 44832 is taken on this machine: " << probe.error().message;
  probe = raf::UdpSocket();
  for (int port : {5561, 5562}) {
    int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    sockaddr_in sa{};
    sa.sin_family = AF_INET;
    sa.sin_port = htons(static_cast<std::uint16_t>(port));
    const bool taken = ::bind(fd, reinterpret_cast<sockaddr*>(&sa), sizeof sa) != 0;
    ::close(fd);
    if (taken) GTEST_SKIP() << "tcp port " << port << " is taken on this machine";
  }
  const fs::path cwd =
      fs::temp_directory_path() / ("raf_clock_noargs_" + std::to_string(::getpid()));
  fs::create_directories(cwd);
  // The setup step first: the shipped config wants keys (var/keys from here).
  const auto keys = shell("cd '" + cwd.string() + "' && '" + std::string(RAF_BINARY_DIR) +
                          "/services/ctl/raf-ctl' keygen --setup 2>&1");
  ASSERT_NE(keys.find("6 made"), std::string::npos) << keys;
  pid_t pid = ::fork();
  if (pid == 0) {
    if (::chdir(cwd.c_str()) != 0) ::_exit(126);
    int fd = ::open("log", O_WRONLY | O_CREAT, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    std::string exe = bin("raf-clock");
    ::execl(exe.c_str(), exe.c_str(), nullptr);
    ::_exit(127);
  }
  const bool answered = eventually([] { return socat_ask(44832, "PING") == "PONG"; }, 5);
  // The shipped broadcast reaches a display started with no arguments either.
  const std::string display =
      shell("cd '" + cwd.string() + "' && '" + bin("raf-clock-display") + "' --once --timeout 3");
  EXPECT_NE(display.find("signal: ok"), std::string::npos) << display;
  EXPECT_NE(display.find("time_left: 10:00"), std::string::npos) << display;
  const auto t = Clock::now();
  ::kill(pid, SIGTERM);
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_LT(seconds_since(t), 1.0);
  EXPECT_TRUE(answered) << shell("cat " + (cwd / "log").string());
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_TRUE(fs::exists(cwd / "var" / "clock.sqlite"));
  fs::remove_all(cwd);
}
