// Finding 1 and 4 against the real processes on loopback, with the keys that
// `raf-ctl keygen --setup` makes: without keys the services refuse to start
// unless told --insecure (and then say so); an anonymous client or an unknown
// key changes nothing; the operator in the journal's events is the key's
// name, whatever the request says; raf-web commands with its own key; and a
// spoofer on the display port never shows a display or raf-web anything.
#include <gtest/gtest.h>

#include <httplib.h>

#include <limits>

#include "../clock/harness.hpp"
#include "raf/auth.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/referee.hpp"
#include "raf/signing.hpp"
#include "raf/zmq_util.hpp"

namespace {

using namespace clock_test;
using namespace std::chrono_literals;

std::string loopback(std::uint16_t port) {
  return "tcp://127.0.0.1:" + std::to_string(port);
}
std::string binary(const std::string& rel) {
  return std::string(RAF_BINARY_DIR) + "/services/" + rel;
}

// The clock's rig with a referee beside it and a keys folder of its own.
struct SecureRig : TestRig {
  std::uint16_t referee_cmd = free_port();
  std::uint16_t web_udp = free_port(SOCK_DGRAM);
  fs::path keys() const { return dir / "keys"; }

  explicit SecureRig(const std::string& name) : TestRig(name) {
    Json s = raf::load_json_file(config() / "services.json").value();
    s["auth"] = {{"keys_dir", keys().string()}, {"insecure", false}};
    auto& r = s["referee"];
    r["cmd_bind"] = loopback(referee_cmd);
    r["pub_bind"] = referee_endpoint();
    r["clock_connect"] = pub_endpoint();
    r["detections_connect"] = loopback(free_port());
    r["journal"] = (dir / "referee.sqlite").string();
    // The display and raf-web each get the datagrams.
    s["clock"]["broadcast"]["targets"] = {{{"address", "127.0.0.1"}, {"port", display_port}},
                                          {{"address", "127.0.0.1"}, {"port", web_udp}}};
    s["web"]["clock_udp_port"] = web_udp;
    s["web"]["token_file"] = (dir / "token").string();
    std::ofstream(dir / "token") << "auth-test-token-0123456789\n";
    std::ofstream(config() / "services.json") << s.dump(1);
  }
  std::string keygen() const {
    return shell(binary("ctl/raf-ctl") + " --config " + config().string() + " keygen --setup 2>&1");
  }
  // raf-ctl with the rig's config; the output, then "exit=N".
  std::string ctl(const std::string& args) const {
    return shell(binary("ctl/raf-ctl") + " --config " + config().string() + " " + args +
                 " 2>&1; echo exit=$?");
  }
  std::unique_ptr<Process> referee(const std::vector<std::string>& extra = {}) const {
    std::vector<std::string> argv = {binary("referee/raf-referee"), "--config", config().string()};
    argv.insert(argv.end(), extra.begin(), extra.end());
    return std::make_unique<Process>(argv, dir / "referee.log");
  }
  std::unique_ptr<Process> clock(const std::vector<std::string>& extra = {}) const {
    std::vector<std::string> argv = {bin("raf-clock"), "--config", config().string(), "--seed",
                                     "3"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    return std::make_unique<Process>(argv, dir / "clock.log");
  }
  raf::CurveClientOptions key_of(const std::string& client, const std::string& server) const {
    raf::AuthSettings auth;
    auth.keys_dir = keys();
    return raf::client_curve(auth, server, client).value().value();
  }
};

raf::proto::CommandRequest request(const std::string& command, const Json& args = Json::object()) {
  static int n = 0;
  raf::proto::CommandRequest r;
  r.seq = 1;
  r.stamp_ns = 1;
  r.id = "auth-" + std::to_string(++n);
  r.command = command;
  r.args = args;
  return r;
}

raf::Result<raf::proto::CommandReply> send(const std::string& endpoint,
                                           const raf::proto::CommandRequest& r,
                                           const std::optional<raf::CurveClientOptions>& curve,
                                           std::chrono::milliseconds timeout = 3000ms) {
  return raf::send_command(endpoint, r, timeout, curve);
}

TEST(AuthLive, WithoutKeysTheServicesRefuseToStartAndSayWhy) {
  SecureRig rig("nokeys");
  const std::string cfg = " --config " + rig.config().string() + " 2>&1; echo exit=$?";
  for (const auto& program :
       {binary("referee/raf-referee"), bin("raf-clock"), binary("web/raf-web") + " --port 0"}) {
    const auto out = shell("timeout 20 " + program + cfg);
    EXPECT_NE(out.find("exit=2"), std::string::npos) << program << ": " << out;
    EXPECT_NE(out.find("raf-ctl keygen --setup"), std::string::npos) << program << ": " << out;
    EXPECT_NE(out.find("--insecure"), std::string::npos) << program << ": " << out;
  }
}

TEST(AuthLive, InsecureIsAChoiceThatIsSaidAtStartAndInTheStatus) {
  SecureRig rig("insecure");
  auto referee = rig.referee({"--insecure"});
  const auto ep = loopback(rig.referee_cmd);
  ASSERT_TRUE(eventually([&] { return send(ep, request("status"), {}, 500ms).ok(); }, 10))
      << referee->log();
  auto status = send(ep, request("status"), {});
  EXPECT_EQ(status->result["auth"]["mode"], "insecure");
  EXPECT_EQ(status->result["auth"]["caller"], "unauthenticated");
  EXPECT_NE(referee->log().find("INSECURE"), std::string::npos) << referee->log();
}

// Collects referee.event messages in the background.
struct EventTap {
  zmq::context_t ctx{1};
  zmq::socket_t sub{ctx, zmq::socket_type::sub};
  explicit EventTap(const std::string& ep) {
    sub.set(zmq::sockopt::subscribe, raf::proto::RefereeEvent::kTopic);
    sub.connect(ep);
  }
  std::vector<raf::proto::RefereeEvent> drain(double seconds) {
    std::vector<raf::proto::RefereeEvent> out;
    const auto start = Clock::now();
    while (seconds_since(start) < seconds) {
      auto got = raf::recv_topic_message(sub, 50ms);
      if (got.status != raf::RecvStatus::Ok) continue;
      auto e = raf::proto::decode<raf::proto::RefereeEvent>(got.message.body);
      if (e) out.push_back(*e);
    }
    return out;
  }
};

TEST(AuthLive, OnlyListedKeysCommandAndTheJournalNamesTheKey) {
  SecureRig rig("keys");
  const auto made = rig.keygen();
  ASSERT_NE(made.find("6 made"), std::string::npos) << made;
  auto referee = rig.referee();
  auto clock = rig.clock();
  const auto referee_ep = loopback(rig.referee_cmd);
  const auto op = rig.key_of("operator", "referee");
  ASSERT_TRUE(eventually([&] { return send(referee_ep, request("status"), op, 500ms).ok(); }, 10))
      << referee->log();
  EventTap tap(rig.referee_endpoint());

  // raf-ctl takes the operator's key from the keys folder.
  auto out = rig.ctl("start-trial --round 1");
  ASSERT_NE(out.find("exit=0"), std::string::npos) << out << clock->log();
  out = rig.ctl("start-run");
  ASSERT_NE(out.find("exit=0"), std::string::npos) << out;
  ASSERT_TRUE(eventually(
      [&] {
        auto st = send(referee_ep, request("status"), op, 500ms);
        return st && st->result.value("run_active", false);
      },
      10));
  auto status = send(referee_ep, request("status"), op);
  EXPECT_EQ(status->result["auth"]["mode"], "curve");
  EXPECT_EQ(status->result["auth"]["caller"], "operator");
  EXPECT_EQ(status->result["auth"]["allowed_clients"], 2);

  // Anonymous, and a key nobody listed: no answer, no change.
  auto anonymous = send(referee_ep, request("score", {{"delta", 1}, {"reason", "x"}}), {}, 800ms);
  EXPECT_FALSE(anonymous.ok());
  auto stranger_keys = raf::make_curve_keypair().value();
  raf::CurveClientOptions stranger{stranger_keys, op.server_public_z85};
  auto refused = send(referee_ep, request("reset_run"), stranger, 800ms);
  EXPECT_FALSE(refused.ok());
  auto clock_anon = command(rig.cmd_endpoint(), "stop_trial");
  EXPECT_FALSE(clock_anon.ok());

  // The operator's key names the change, whatever the request says.
  auto scored = send(referee_ep,
                     request("score", {{"delta", 1}, {"reason", "spoof"}, {"by", "mallory"}}), op);
  ASSERT_TRUE(scored.ok()) << scored.error().message;
  EXPECT_TRUE(scored->ok) << scored->error.value_or("");
  out = rig.ctl("--as web score -1 --reason check");
  EXPECT_NE(out.find("exit=0"), std::string::npos) << out;
  out = rig.ctl("--as nobody status");
  EXPECT_EQ(out.find("exit=0"), std::string::npos) << out;  // no such key

  std::vector<std::string> by;
  for (const auto& e : tap.drain(1.5))
    if (e.detail.is_object() && e.detail.contains("by")) by.push_back(e.detail["by"]);
  EXPECT_EQ(by, (std::vector<std::string>{"operator", "web"}));
  status = send(referee_ep, request("status"), op);
  EXPECT_EQ(status->result["score"], 0);  // +1 then -1, nothing from the others
  EXPECT_GE(status->result["commands"]["denied"].get<int>(), 1);
  auto clock_status = send(rig.cmd_endpoint(), request("status"), rig.key_of("operator", "clock"));
  ASSERT_TRUE(clock_status.ok());
  EXPECT_TRUE(
      clock_status->result["trial_active"].get<bool>());  // the anonymous stop changed nothing
  EXPECT_TRUE(clock_status->result["display"]["signed"].get<bool>());
}

// A spoofer on loopback UDP: unsigned datagrams, datagrams signed with
// another key, and a real one replayed with a changed score, all with seq
// and stamp INT64_MAX, at 50 Hz.
class Spoofer {
 public:
  Spoofer(std::vector<std::uint16_t> ports) : ports_(std::move(ports)) {
    thread_ = std::thread([this] { run(); });
  }
  ~Spoofer() {
    stop_ = true;
    thread_.join();
  }
  int sent() const { return sent_; }

 private:
  void run() {
    auto socket = raf::UdpSocket::bind("127.0.0.1", 0).value();
    auto forger = raf::make_signing_key().value();
    raf::proto::ClockState fake;
    fake.seq = static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
    fake.stamp_ns = std::numeric_limits<std::int64_t>::max();
    fake.score = 99;
    fake.trial_active = true;
    const std::string json = raf::proto::encode(fake);
    const std::string kinds[] = {json, raf::sign_datagram(raf::kClockDisplayDomain, json, forger),
                                 json + "\nsig:" + std::string(88, 'A')};
    for (int i = 0; !stop_; ++i) {
      for (auto port : ports_) (void)socket.send_to({"127.0.0.1", port}, kinds[i % 3]);
      ++sent_;
      std::this_thread::sleep_for(20ms);
    }
  }
  std::vector<std::uint16_t> ports_;
  std::atomic<bool> stop_{false};
  std::atomic<int> sent_{0};
  std::thread thread_;
};

// The port raf-web says it listens on (it binds port 0), or 0 after 15 s.
int listening_port(const Process& web) {
  int port = 0;
  eventually(
      [&] {
        const auto log = web.log();
        const auto at = log.find("listening on port ");
        if (at == std::string::npos) return false;
        port = std::stoi(log.substr(at + 18));
        return true;
      },
      15);
  return port;
}

TEST(AuthLive, SpoofedDisplayDatagramsAreDroppedByTheDisplayAndRafWeb) {
  SecureRig rig("spoof");
  ASSERT_NE(rig.keygen().find("made"), std::string::npos);
  auto clock = rig.clock();
  PipedProcess display({bin("raf-clock-display"), "--config", rig.config().string(), "--port",
                        std::to_string(rig.display_port), "--bind", "127.0.0.1", "--plain",
                        "--no-color", "--interval-ms", "200"});
  Process web({binary("web/raf-web"), "--config", rig.config().string(), "--port", "0", "--bind",
               "127.0.0.1"},
              rig.dir / "web.log");
  const int web_port = listening_port(web);
  ASSERT_GT(web_port, 0) << web.log();
  // The real broadcast reaches the display first.
  std::optional<std::vector<std::string>> block;
  ASSERT_TRUE(eventually(
      [&] {
        block = read_block(display, 1.0);
        return block && field(*block, "signal") == "ok";
      },
      10))
      << clock->log();

  Spoofer spoofer({rig.display_port, rig.web_udp});
  const auto start = Clock::now();
  int blocks = 0;
  std::uint64_t last_seq = 0;
  while (seconds_since(start) < 4.0) {
    block = read_block(display, 2.0);
    ASSERT_TRUE(block.has_value());
    ++blocks;
    EXPECT_EQ(field(*block, "signal"), "ok");
    EXPECT_EQ(field(*block, "score"), "0");
    const auto seq = std::stoull(field(*block, "seq"));
    EXPECT_LT(seq, 1'000'000u);
    EXPECT_GE(seq, last_seq);  // the clock's own datagrams, still moving on
    last_seq = seq;
  }
  EXPECT_GE(blocks, 10);
  EXPECT_GE(spoofer.sent(), 100);
  EXPECT_GT(last_seq, 20u);

  httplib::Client http("127.0.0.1", web_port);
  auto health = http.Get("/api/health");
  ASSERT_TRUE(health && health->status == 200);
  const Json h = Json::parse(health->body);
  const std::string dump = h.dump();
  EXPECT_EQ(dump.find("\"score\":99"), std::string::npos) << dump;
  // The forgeries are counted, and the real datagrams keep coming.
  const Json& udp = h["sources"]["clock_udp"];
  EXPECT_GE(udp["bad"].get<int>(), 50) << dump;
  EXPECT_GE(udp["messages"].get<int>(), 20) << dump;
  const std::string last_error = udp["last_error"];
  EXPECT_TRUE(last_error == "unsigned" || last_error == "bad signature") << dump;
  auto snapshot = http.Get("/api/snapshot");
  ASSERT_TRUE(snapshot && snapshot->status == 200);
  EXPECT_EQ(snapshot->body.find("\"score\":99"), std::string::npos);
}

TEST(AuthLive, RafWebCommandsWithItsOwnKey) {
  SecureRig rig("web");
  ASSERT_NE(rig.keygen().find("made"), std::string::npos);
  auto referee = rig.referee();
  auto clock = rig.clock();
  Process web({binary("web/raf-web"), "--config", rig.config().string(), "--port", "0", "--bind",
               "127.0.0.1"},
              rig.dir / "web.log");
  const int web_port = listening_port(web);
  ASSERT_GT(web_port, 0) << web.log();
  const auto clock_key = rig.key_of("operator", "clock");
  ASSERT_TRUE(eventually(
      [&] { return send(rig.cmd_endpoint(), request("status"), clock_key, 500ms).ok(); }, 10));
  httplib::Client http("127.0.0.1", web_port);
  httplib::Headers auth = {{"X-Raf-Token", "auth-test-token-0123456789"}};
  auto posted =
      http.Post("/api/command", auth, R"({"command": "start_trial"})", "application/json");
  ASSERT_TRUE(posted) << web.log();
  EXPECT_EQ(posted->status, 200) << posted->body << web.log();
  auto st = send(rig.cmd_endpoint(), request("status"), clock_key);
  ASSERT_TRUE(st.ok());
  EXPECT_TRUE(st->result["trial_active"].get<bool>()) << posted->body;
}

}  // namespace
