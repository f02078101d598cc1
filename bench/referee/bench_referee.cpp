// bench_referee: feeds N cameras x fps of simulated detections, paced at real
// time, into one raf-referee process (its own process, real ZeroMQ on
// loopback), and measures for each frame the time from its capture stamp to
// the referee's publication of a state caused by it (last_frame), the frames
// never published or published more than one period late, and the referee's
// CPU from /proc. Where the time goes: the referee's own per-stage times
// (its `status`: decode and fusion, the engine, the journal's commits synced
// or only written, publishing) and how long it waited for a CPU
// (/proc/PID/schedstat). Last line: JSON.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <thread>

#include "raf/command_server.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/referee.hpp"
#include "raf/referee/fusion.hpp"
#include "raf/zmq_util.hpp"
#include "two_cameras.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}
std::int64_t mono_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

int free_port() {
  zmq::context_t ctx;
  zmq::socket_t s(ctx, zmq::socket_type::pub);
  s.bind("tcp://127.0.0.1:*");
  const std::string ep = s.get(zmq::sockopt::last_endpoint);
  return std::stoi(ep.substr(ep.rfind(':') + 1));
}
std::string loopback(int port) {
  return "tcp://127.0.0.1:" + std::to_string(port);
}

// The referee's CPU time so far (user + system), from /proc/PID/stat.
double cpu_seconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto close = text.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream rest(text.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// The time the referee's threads waited on a run queue so far, ms
// (/proc/PID/schedstat, its second number, summed over its tasks).
double runqueue_wait_ms(pid_t pid) {
  double total = 0;
  std::error_code ec;
  for (const auto& task : fs::directory_iterator("/proc/" + std::to_string(pid) + "/task", ec)) {
    std::ifstream in(task.path() / "schedstat");
    double on_cpu = 0, waiting = 0;
    if (in >> on_cpu >> waiting) total += waiting / 1e6;
  }
  return total;
}

std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::min<double>(v.size() - 1, q * (v.size() - 1) + 0.5));
  return v[i];
}

// Parts moving about the field: two carried round loops, two resting.
std::map<int, Eigen::Vector2d> world(double t) {
  return {{40, {-695, 535}},
          {41, {300 * std::cos(0.8 * t), 200 * std::sin(0.8 * t)}},
          {42, {293, 150}},
          {43, {-400 + 150 * std::sin(1.3 * t), -300}}};
}

struct Options {
  int cameras = 4;
  double fps = 30;
  double seconds = 10;
  std::string referee;
  std::string config = std::string(RAF_SOURCE_DIR) + "/config";
  bool assert_no_drops = false;
  double max_p99_ms = 0;  // 0: not asserted
  bool sync_every_change = false;
};

}  // namespace

int main(int argc, char** argv) {
  Options o;
  o.referee = std::string(RAF_BINARY_DIR) + "/services/referee/raf-referee";
  CLI::App app{"bench_referee: N cameras at real time into one raf-referee"};
  app.add_option("--cameras", o.cameras, "cameras (default 4)")->check(CLI::Range(1, 8));
  app.add_option("--fps", o.fps, "frames per second per camera (default 30)")
      ->check(CLI::Range(1.0, 120.0));
  app.add_option("--seconds", o.seconds, "how long to feed (default 10)")
      ->check(CLI::Range(1.0, 3600.0));
  app.add_option("--referee", o.referee, "the raf-referee binary");
  app.add_option("--config", o.config, "config folder (field.json, rules.json)");
  app.add_flag("--assert-no-drops", o.assert_no_drops, "exit 1 when a frame is never published");
  app.add_option("--max-p99-ms", o.max_p99_ms, "exit 1 when the latency p99 is above this");
  app.add_flag("--journal-sync-every-change", o.sync_every_change,
               "the referee waits for the disk at every change (the old journal, to compare)");
  CLI11_PARSE(app, argc, argv);

  // The referee's configuration: the shipped field and rules, our endpoints.
  const fs::path dir =
      fs::temp_directory_path() / ("raf-bench-referee-" + std::to_string(getpid()));
  fs::create_directories(dir);
  for (const char* f : {"field.json", "rules.json", "parts.json", "cameras.json"}) {
    if (fs::exists(fs::path(o.config) / f)) {
      fs::copy_file(fs::path(o.config) / f, dir / f, fs::copy_options::overwrite_existing);
    }
  }
  std::vector<std::string> camera_eps;
  for (int i = 0; i < o.cameras; ++i) camera_eps.push_back(loopback(free_port()));
  const std::string clock_ep = loopback(free_port()), pub_ep = loopback(free_port());
  const std::string cmd_ep = loopback(free_port());
  nlohmann::json services = {{"schema", "raf.services/1"},
                             {"referee",
                              {{"cameras", camera_eps},
                               {"clock_connect", clock_ep},
                               {"pub_bind", pub_ep},
                               {"cmd_bind", cmd_ep},
                               {"journal", (dir / "referee.sqlite").string()}}},
                             {"auth", {{"insecure", true}}}};
  if (o.cameras == 1) services["referee"]["tracking"] = "kalman";  // the fused path still
  std::ofstream(dir / "services.json") << services.dump(2);

  zmq::context_t ctx;
  std::vector<zmq::socket_t> cams;
  for (const auto& ep : camera_eps) {
    cams.emplace_back(ctx, zmq::socket_type::xpub);
    cams.back().set(zmq::sockopt::sndhwm, 10000);
    cams.back().bind(ep);
  }
  zmq::socket_t clock(ctx, zmq::socket_type::xpub);
  clock.bind(clock_ep);

  const std::string log_file = (dir / "referee.log").string();
  std::vector<std::string> args = {o.referee,    "--config",    dir.string(),
                                   "--insecure", "--log-level", "warn"};
  if (o.sync_every_change) args.push_back("--journal-sync-every-change");
  std::vector<char*> argv_c;
  for (auto& a : args) argv_c.push_back(a.data());
  argv_c.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 2, log_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                   0644);
  pid_t pid = 0;
  if (posix_spawn(&pid, o.referee.c_str(), &actions, nullptr, argv_c.data(), environ) != 0) {
    std::cerr << "cannot start " << o.referee << "\n";
    return 2;
  }
  auto stop_referee = [&] {
    kill(pid, SIGTERM);
    int status = 0;
    waitpid(pid, &status, 0);
    return status;
  };
  // Wait for every subscription: each camera's and the clock's.
  for (auto* pub : [&] {
         std::vector<zmq::socket_t*> v{&clock};
         for (auto& c : cams) v.push_back(&c);
         return v;
       }()) {
    pub->set(zmq::sockopt::rcvtimeo, 10000);
    zmq::message_t sub;
    if (!pub->recv(sub)) {
      std::cerr << "the referee never subscribed (log: " << log_file << ")\n";
      stop_referee();
      return 2;
    }
  }

  // The states, received on their own thread.
  std::mutex mu;
  std::map<std::pair<std::string, std::int64_t>, std::int64_t> captured, published;
  // The referee's own wall stamp of each publication: a late frame is late
  // at the referee (stamped late) or only on its way to the bench.
  std::map<std::pair<std::string, std::int64_t>, std::int64_t> stamped;
  std::atomic<bool> receiving{true};
  std::atomic<int> states{0};
  std::thread receiver([&] {
    zmq::socket_t sub(ctx, zmq::socket_type::sub);
    sub.set(zmq::sockopt::subscribe, raf::proto::RefereeState::kTopic);
    sub.set(zmq::sockopt::rcvhwm, 100000);
    sub.connect(pub_ep);
    while (receiving) {
      auto got = raf::recv_topic_message(sub, 100ms);
      if (got.status != raf::RecvStatus::Ok) continue;
      const auto at = wall_ns();
      auto s = raf::proto::decode<raf::proto::RefereeState>(got.message.body);
      if (!s || !s->last_frame) continue;
      ++states;
      std::lock_guard lock(mu);
      published.try_emplace({s->last_frame->camera_id, s->last_frame->frame}, at);
      stamped.try_emplace({s->last_frame->camera_id, s->last_frame->frame}, s->stamp_ns);
    }
  });
  std::this_thread::sleep_for(300ms);  // the receiver's subscription

  auto send_clock = [&](const std::string& event, int seq) {
    raf::proto::ClockRun m;
    m.seq = static_cast<std::uint64_t>(seq);
    m.event = event;
    m.trial_id = 1;
    m.round = 3;
    m.run = event == "run_started" ? 1 : 0;
    m.mono_ns = mono_ns();
    m.stamp_ns = wall_ns();
    if (event == "run_started") m.draw = {{1, 40, "B"}, {2, 41, "G"}, {3, 42, "G"}, {4, 43, "R"}};
    raf::send_topic_message(clock, raf::proto::ClockRun::kTopic, raf::proto::encode(m));
  };
  send_clock("trial_started", 1);
  send_clock("run_started", 2);
  std::this_thread::sleep_for(200ms);

  // The cameras round the field, each at its own phase of the period.
  raf::referee::FusionSettings fusion;
  std::vector<raf::test::SimCamera> sims;
  for (int i = 0; i < o.cameras; ++i) {
    const double a = 2 * M_PI * (i + 0.5) / o.cameras;
    raf::test::SimCamera c{"cam" + std::to_string(i),
                           {1300 * std::cos(a), 900 * std::sin(a), 1700}};
    c.phase_ns = static_cast<std::int64_t>(1e9 / o.fps * i / o.cameras);
    c.rng.seed(static_cast<unsigned>(i + 1));
    sims.push_back(c);
  }
  const auto period_ns = static_cast<std::int64_t>(1e9 / o.fps);
  const auto frames_per_camera = static_cast<std::int64_t>(o.seconds * o.fps);
  const double cpu0 = cpu_seconds(pid);
  const double wait0 = runqueue_wait_ms(pid);
  const auto start = Clock::now();
  const std::int64_t wall0 = wall_ns();
  int sender_late = 0;
  std::int64_t frames_in = 0;
  for (std::int64_t k = 0; k < frames_per_camera; ++k) {
    for (auto& cam : sims) {
      const auto due = start + std::chrono::nanoseconds(k * period_ns + cam.phase_ns);
      std::this_thread::sleep_until(due);
      if (Clock::now() - due > 5ms) ++sender_late;
      const std::int64_t t = wall_ns();
      auto d = cam.frame(t, k, world(static_cast<double>(t - wall0) / 1e9), fusion);
      {
        std::lock_guard lock(mu);
        captured[{d.camera_id, d.frame}] = t;
      }
      raf::send_topic_message(cams[static_cast<std::size_t>(&cam - sims.data())],
                              raf::proto::Detections::kTopic, raf::proto::encode(d));
      ++frames_in;
    }
  }
  const double fed_s = std::chrono::duration<double>(Clock::now() - start).count();
  const double cpu1 = cpu_seconds(pid);
  const double wait1 = runqueue_wait_ms(pid);
  std::this_thread::sleep_for(500ms);  // the last states
  receiving = false;
  receiver.join();
  raf::proto::CommandRequest status_request;
  status_request.id = "bench-status";
  status_request.command = "status";
  nlohmann::json timing = nullptr, journal = nullptr;
  if (auto reply = raf::send_command(cmd_ep, status_request, 3000ms); reply && reply->ok) {
    timing = reply->result.value("timing_ms", nlohmann::json());
    journal = reply->result.value("journal", nlohmann::json());
  }
  const int status = stop_referee();

  std::vector<double> latency_ms, at_referee_ms;
  int dropped = 0, late = 0, late_at_referee = 0;
  for (const auto& [key, t] : captured) {
    const auto it = published.find(key);
    if (it == published.end()) {
      ++dropped;
      continue;
    }
    const double ms = static_cast<double>(it->second - t) / 1e6;
    latency_ms.push_back(ms);
    late += ms > 1e3 / o.fps ? 1 : 0;
    const double referee_ms = static_cast<double>(stamped.at(key) - t) / 1e6;
    at_referee_ms.push_back(referee_ms);
    late_at_referee += referee_ms > 1e3 / o.fps ? 1 : 0;
  }
  const double cpu_percent = 100 * (cpu1 - cpu0) / fed_s;
  std::cout << "referee: exit status " << status << ", log " << log_file << "\n";
  std::cout << "frames sent " << frames_in << ", published " << latency_ms.size() << ", dropped "
            << dropped << ", late " << late << " (sender behind by > 5 ms: " << sender_late
            << "), states " << states << "\n";
  nlohmann::json out = {{"cameras", o.cameras},
                        {"fps", o.fps},
                        {"seconds", o.seconds},
                        {"frames_in", frames_in},
                        {"frames_dropped", dropped},
                        {"frames_late", dropped + late},
                        {"latency_p50_ms", percentile(latency_ms, 0.5)},
                        {"latency_p99_ms", percentile(latency_ms, 0.99)},
                        {"latency_max_ms", percentile(latency_ms, 1.0)},
                        {"late_at_referee", late_at_referee},
                        {"referee_latency_p99_ms", percentile(at_referee_ms, 0.99)},
                        {"referee_latency_max_ms", percentile(at_referee_ms, 1.0)},
                        {"referee_cpu_percent", cpu_percent},
                        {"referee_runqueue_wait_ms", wait1 - wait0},
                        {"referee_stages_ms", timing},
                        {"journal", journal},
                        {"sender_late", sender_late},
                        {"load_average", load_average()}};
  std::cout << out.dump() << std::endl;
  std::error_code ec;
  if (dropped == 0 && status == 0) fs::remove_all(dir, ec);  // else kept: the referee's log
  if (o.assert_no_drops && dropped > 0) return 1;
  if (o.max_p99_ms > 0 && percentile(latency_ms, 0.99) > o.max_p99_ms) return 1;
  return 0;
}
