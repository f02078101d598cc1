// The contract between raf-clock and raf-referee, with both real processes
// and raf-ctl as the operator: the referee follows the clock's clock.run
// (trial, round, run, draw), and the clock's display and robots' answers
// carry the referee's parts.
#include <gtest/gtest.h>

#include <cstdlib>
#include <map>

#include "harness.hpp"

using namespace clock_test;

namespace {

// unshare --fork waits for its child and passes no signal on: SIGTERM goes to
// the child itself (the clock), then unshare exits with it. Returns how long
// the clock took to stop.
double stop_in_namespace(Process& unshare) {
  const auto t = Clock::now();
  const std::string children = "/proc/" + std::to_string(unshare.pid()) + "/task/" +
                               std::to_string(unshare.pid()) + "/children";
  std::ifstream in(children);
  for (pid_t child; in >> child;) ::kill(child, SIGTERM);
  unshare.wait(std::chrono::seconds(10));  // reaps it
  return seconds_since(t);
}

std::string ctl(const TestRig& rig, const std::string& args) {
  return shell("'" + std::string(RAF_BINARY_DIR) + "/services/ctl/raf-ctl' --config '" +
               rig.config().string() + "' --clock " + rig.cmd_endpoint() + " " + args + " 2>&1");
}

// Both ZeroMQ links up, which PUB/SUB needs before a run starts (it drops
// what comes before a subscription): the referee has taken a clock message,
// and the clock has seen a referee.state. Waited on, not slept for.
bool links_up(const TestRig& rig, const std::string& referee_ep) {
  return eventually(
             [&] {
               auto st = command(referee_ep, "status");
               return st && st->result["clock_link"].value("messages", 0) > 0;
             },
             10) &&
         eventually(
             [&] {
               auto st = command(rig.cmd_endpoint(), "status");
               return st && st->result["referee"].value("seen", false);
             },
             10);
}

}  // namespace

TEST(ClockWithReferee, TheRefereeFollowsTheClocksRunAndTheDisplayShowsItsParts) {
  TestRig rig("referee");
  const std::uint16_t referee_cmd = free_port();
  const std::uint16_t detections = free_port();
  Json services = raf::load_json_file(rig.config() / "services.json").value();
  services["referee"]["clock_connect"] = rig.pub_endpoint();
  services["referee"]["pub_bind"] = rig.referee_endpoint();
  services["referee"]["cmd_bind"] = "tcp://127.0.0.1:" + std::to_string(referee_cmd);
  services["referee"]["detections_connect"] = "tcp://127.0.0.1:" + std::to_string(detections);
  services["referee"]["journal"] = (rig.dir / "referee.sqlite").string();
  std::ofstream(rig.config() / "services.json") << services.dump(1);

  Process referee({std::string(RAF_BINARY_DIR) + "/services/referee/raf-referee", "--config",
                   rig.config().string()},
                  rig.dir / "referee.log");
  Process clock({bin("raf-clock"), "--config", rig.config().string(), "--seed", "5"},
                rig.dir / "clock.log");
  ASSERT_TRUE(eventually([&] { return command(rig.cmd_endpoint(), "status").ok(); }, 10))
      << clock.log();
  ASSERT_TRUE(links_up(rig, "tcp://127.0.0.1:" + std::to_string(referee_cmd)))
      << referee.log() << clock.log();

  const std::string started = ctl(rig, "start-trial --round 3");
  EXPECT_NE(started.find("ok"), std::string::npos) << started;
  const std::string run_out = ctl(rig, "start-run");
  auto run = command(rig.cmd_endpoint(), "status");
  ASSERT_TRUE(run && run->ok) << run_out;
  const std::string incoming = run->result["incoming"];
  ASSERT_EQ(incoming.size(), 4u) << run_out;

  // The referee took the clock's trial, run and draw: the clock believes its state.
  ASSERT_TRUE(eventually(
      [&] {
        auto st = command(rig.cmd_endpoint(), "status");
        return st && st->result["referee"].value("describes_this_run", false);
      },
      5))
      << referee.log();
  auto referee_status = command("tcp://127.0.0.1:" + std::to_string(referee_cmd), "status");
  ASSERT_TRUE(referee_status && referee_status->ok);
  const Json& rs = referee_status->result;
  EXPECT_EQ(rs["trial_id"], run->result["trial_id"]) << rs.dump();
  EXPECT_EQ(rs["round"], 3);
  EXPECT_EQ(rs["run"], 1);
  EXPECT_EQ(rs["run_active"], true);
  ASSERT_EQ(rs["parts"].size(), 4u) << rs.dump();
  std::map<int, Json> referee_parts;
  for (const auto& p : rs["parts"]) {
    const int id = p["id"];
    referee_parts[id] = p;
    // The referee's part types are the clock's draw, slot by slot.
    EXPECT_EQ(p["initial_type"].get<std::string>(),
              std::string(1, incoming.at(static_cast<std::size_t>(id - 40))))
        << p.dump();
  }

  // The display shows the referee's parts, in the colours of the drawn types.
  const std::string out =
      shell("'" + bin("raf-clock-display") + "' --config '" + rig.config().string() + "' --port " +
            std::to_string(rig.display_port) + " --once --timeout 3");
  std::vector<std::string> lines;
  std::stringstream ss(out);
  for (std::string l; std::getline(ss, l);) lines.push_back(l);
  EXPECT_EQ(field(lines, "run"), "1") << out;
  EXPECT_EQ(field(lines, "round"), "3") << out;
  EXPECT_EQ(field(lines, "incoming"), incoming) << out;
  const char* colours[] = {"Red", "Green", "Blue"};
  for (int slot = 0; slot < 4; ++slot) {
    const char t = incoming[static_cast<std::size_t>(slot)];
    const std::string colour = colours[t == 'R' ? 0 : t == 'G' ? 1 : 2];
    const std::string shown = field(lines, "part " + std::to_string(40 + slot));
    EXPECT_EQ(shown.rfind(colour + " ", 0), 0u) << "part " << 40 + slot << ": " << shown;
    const Json& rp = referee_parts[40 + slot];
    EXPECT_EQ(shown, rp["color"].get<std::string>() + " " + rp["state"].get<std::string>() + " -");
  }
  EXPECT_EQ(socat_ask(rig.robot_port, "IWP"), incoming);
  EXPECT_EQ(socat_ask(rig.robot_port, "OWP"), "XXXX");  // nothing delivered yet

  const std::string stopped = ctl(rig, "stop-run");
  EXPECT_NE(stopped.find("ok"), std::string::npos) << stopped;
  EXPECT_EQ(socat_ask(rig.robot_port, "IWP"), "STOP");
  EXPECT_LT(stop_seconds(clock), 1.0);
  EXPECT_LT(stop_seconds(referee), 1.0);
}

// The clock on a host whose monotonic clock has another base (a time
// namespace 1 day ahead, as another machine's boot would be): the referee
// still starts and stops the run with the clock, its run time is the clock's
// and the recorded run lasted what the clock says.
TEST(ClockWithReferee, TheyAgreeOnTheRunWhenTheClockHostsTimeDiffers) {
  if (::geteuid() != 0 || !fs::exists("/usr/bin/unshare") ||
      std::system("/usr/bin/unshare -T --fork --monotonic 86400 /bin/true >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "needs root and time namespaces (unshare -T)";
  TestRig rig("referee-timens");
  const std::uint16_t referee_cmd = free_port();
  Json services = raf::load_json_file(rig.config() / "services.json").value();
  services["referee"]["clock_connect"] = rig.pub_endpoint();
  services["referee"]["pub_bind"] = rig.referee_endpoint();
  services["referee"]["cmd_bind"] = "tcp://127.0.0.1:" + std::to_string(referee_cmd);
  services["referee"]["detections_connect"] = "tcp://127.0.0.1:" + std::to_string(free_port());
  services["referee"]["journal"] = (rig.dir / "referee.sqlite").string();
  std::ofstream(rig.config() / "services.json") << services.dump(1);
  const std::string referee_ep = "tcp://127.0.0.1:" + std::to_string(referee_cmd);

  Process referee({std::string(RAF_BINARY_DIR) + "/services/referee/raf-referee", "--config",
                   rig.config().string()},
                  rig.dir / "referee.log");
  Process clock(
      {"/usr/bin/unshare", "-T", "--fork", "--kill-child=SIGTERM", "--monotonic", "86400",
       "--boottime", "86400", bin("raf-clock"), "--config", rig.config().string(), "--seed", "5"},
      rig.dir / "clock.log");
  ASSERT_TRUE(eventually([&] { return command(rig.cmd_endpoint(), "status").ok(); }, 10))
      << clock.log();
  ASSERT_TRUE(links_up(rig, referee_ep)) << referee.log() << clock.log();
  ASSERT_NE(ctl(rig, "start-trial --round 1").find("ok"), std::string::npos);
  ASSERT_NE(ctl(rig, "start-run").find("ok"), std::string::npos);
  ASSERT_TRUE(eventually(
      [&] {
        auto st = command(referee_ep, "status");
        return st && st->result.value("run_active", false);
      },
      5))
      << referee.log();
  // During the run: the referee's run time is the clock's (ticks, 1 Hz).
  // The run goes on until the clock says 1.5 s, so that ticks have come.
  ASSERT_TRUE(eventually(
      [&] {
        auto st = command(rig.cmd_endpoint(), "status");
        return st && st->result.value("run_time_s", 0.0) >= 1.5;
      },
      5))
      << clock.log();
  auto c = command(rig.cmd_endpoint(), "status");
  auto r = command(referee_ep, "status");
  ASSERT_TRUE(c && r);
  EXPECT_NEAR(r->result["run_time_s"].get<double>(), c->result["run_time_s"].get<double>(), 1.1)
      << r->result.dump();
  EXPECT_EQ(r->result["clock_link"]["steps"], 0) << r->result["clock_link"].dump();
  EXPECT_GE(r->result["clock_link"]["messages"].get<int>(), 3);

  ASSERT_NE(ctl(rig, "stop-run").find("ok"), std::string::npos);
  ASSERT_TRUE(eventually(
      [&] {
        auto st = command(referee_ep, "status");
        return st && !st->result.value("run_active", true);
      },
      5));
  auto clock_after = command(rig.cmd_endpoint(), "status");
  auto referee_after = command(referee_ep, "status");
  ASSERT_TRUE(clock_after && referee_after);
  const double clock_run_s = clock_after->result["run_time_s"];
  ASSERT_GT(clock_run_s, 1.4);
  EXPECT_NEAR(referee_after->result["run_time_s"].get<double>(), clock_run_s, 1e-6);
  ASSERT_EQ(referee_after->result["best_runs"].size(), 1u);
  EXPECT_NEAR(referee_after->result["best_runs"][0]["time_s"].get<double>(), clock_run_s, 1e-6);
  EXPECT_LT(stop_in_namespace(clock), 1.5);
  EXPECT_LT(stop_seconds(referee), 1.0);
}
