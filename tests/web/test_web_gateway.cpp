// raf-web as a process on loopback: real proto messages in over ZeroMQ and
// UDP, HTTP and SSE out, commands forwarded to a real ROUTER only with the token.
#include "raf/command_server.hpp"
#include "web_fixture.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

namespace raf::test {
namespace {

proto::RefereeState referee_state(std::uint64_t seq, int score, double part41_x) {
  proto::RefereeState s;
  s.seq = seq;
  s.stamp_ns = 1;
  s.round = 2;
  s.trial_id = 7;
  s.trial_active = true;
  s.run = 1;
  s.run_active = true;
  s.run_time_s = 12.5;
  s.score = score;
  proto::PartState p;
  p.id = 41;
  p.initial_type = p.type = "G";
  p.state = "OnField";
  p.color = "Green";
  p.x_mm = part41_x;
  p.y_mm = 150;
  s.parts.push_back(p);
  return s;
}

proto::Detections detections(std::uint64_t seq, double part_x, double reproj_px) {
  proto::Detections d;
  d.seq = seq;
  d.stamp_ns = 1;
  d.t_capture_ns = 1000 + static_cast<std::int64_t>(seq);
  d.camera_id = "cam0";
  d.frame = static_cast<std::int64_t>(seq);
  d.pose_valid = true;
  proto::CameraPose pose;
  // Rotation of pi about x: the camera looks straight down (-z in the field).
  pose.rvec = {3.14159265358979, 0, 0};
  pose.position_mm = {-850, 600, 900};
  pose.reprojection_error_px = reproj_px;
  pose.markers_used = 12;
  d.camera_pose = pose;
  proto::PartObservation p;
  p.id = 41;
  p.x_mm = part_x;
  p.y_mm = 150;
  p.z_mm = 65;
  p.smoothing = "moving";
  d.parts.push_back(p);
  return d;
}

TEST_F(WebGatewayTest, StreamStartsWithASnapshotThenCarriesEveryUpdate) {
  start_gateway();
  EventStreamReader stream(http_port_);
  ASSERT_TRUE(wait_for([&] { return !stream.events().empty(); }, 3s));
  EXPECT_EQ(stream.events().front().event, "snapshot");

  ASSERT_TRUE(publish_until(*referee_pub_, "referee.state", proto::encode(referee_state(1, 3, 100)),
                            [](const Json& s) { return s["referee"].is_object(); }));
  EXPECT_TRUE(wait_for(
      [&] {
        return stream.find("referee", [](const Json& j) { return j["score"] == 3; }).has_value();
      },
      2s));

  // A later state replaces the score, a part moves.
  raf::send_topic_message(*referee_pub_, "referee.state", proto::encode(referee_state(2, 4, 420)));
  auto moved = [&] {
    return stream.find("referee", [](const Json& j) {
      return j["score"] == 4 && std::abs(j["parts"][0]["x_mm"].get<double>() - 420) < 1e-9;
    });
  };
  ASSERT_TRUE(wait_for([&] { return moved().has_value(); }, 2s));

  proto::RefereeEvent ev;
  ev.seq = 3;
  ev.type = "manual_score";
  ev.points = 1;
  ev.reason = "robot pushed by hand";
  raf::send_topic_message(*referee_pub_, "referee.event", proto::encode(ev));
  EXPECT_TRUE(wait_for(
      [&] {
        return stream
            .find("event", [](const Json& j) { return j["reason"] == "robot pushed by hand"; })
            .has_value();
      },
      2s));

  // Keep-alive comments (every 0.3 s here) and the status heartbeat (0.2 s).
  EXPECT_TRUE(
      wait_for([&] { return stream.text().find(": keep-alive") != std::string::npos; }, 2s));
  EXPECT_TRUE(
      stream.find("status", [](const Json& j) { return j["sources"]["referee"]["messages"] >= 3; })
          .has_value());
}

TEST_F(WebGatewayTest, ClockFromTheRunTopicAndTheDatagram) {
  start_gateway();
  proto::ClockRun run;
  run.seq = 1;
  run.event = "run_started";
  run.trial_id = 7;
  run.round = 3;
  run.run = 2;
  run.trial_elapsed_s = 100;
  run.draw = {{1, 40, "B"}, {2, 41, "G"}, {3, 42, "G"}, {4, 43, "R"}};
  ASSERT_TRUE(publish_until(*clock_pub_, "clock.run", proto::encode(run),
                            [](const Json& s) { return s["clock"].is_object(); }));
  Json clock = get_json("/api/snapshot")["clock"];
  EXPECT_EQ(clock["run_active"], true);
  EXPECT_EQ(clock["round"], 3);
  EXPECT_EQ(clock["incoming"], "BGGR");
  // Only clock.run heard: time left from rules.json's 600 s trial.
  EXPECT_NEAR(clock["trial_left_s"].get<double>(), 500.0, 1e-9);

  proto::ClockState st;
  st.seq = 1;
  st.round = 3;
  st.run = 2;
  st.trial_active = st.run_active = true;
  st.trial_left_s = 432.1;
  st.run_time_s = 33.3;
  st.score = 5;
  st.parts = {{40, "White", "Done", 21.5}};
  ASSERT_TRUE(wait_for(
      [&] {
        send_datagram(proto::encode(st));
        std::this_thread::sleep_for(30ms);
        return get_json("/api/snapshot")["clock"]["source"] == "udp";
      },
      3s));
  clock = get_json("/api/snapshot")["clock"];
  EXPECT_NEAR(clock["trial_left_s"].get<double>(), 432.1, 1e-9);
  EXPECT_EQ(clock["score"], 5);
  EXPECT_EQ(clock["parts"][0]["arrival_s"], 21.5);
  // The draw from clock.run is kept next to the datagram's figures.
  EXPECT_EQ(clock["incoming"], "BGGR");  // an empty datagram field keeps the draw's letters
  EXPECT_EQ(clock["draw"].size(), 4u);
}

TEST_F(WebGatewayTest, CameraPoseAndReprojectionErrorReachTheSnapshot) {
  start_gateway();
  ASSERT_TRUE(publish_until(*camera_pub_, "detections", proto::encode(detections(1, -300, 0.42)),
                            [](const Json& s) { return s["camera"].is_object(); }));
  Json cam = get_json("/api/snapshot")["camera"];
  EXPECT_NEAR(cam["reprojection_error_px"].get<double>(), 0.42, 1e-12);
  EXPECT_EQ(cam["markers_used"], 12);
  EXPECT_NEAR(cam["position_mm"][0].get<double>(), -850, 1e-9);
  // Looking straight down.
  EXPECT_NEAR(cam["view_dir"][2].get<double>(), -1.0, 1e-6);
  // The page's keys say their units, as the wire's do.
  EXPECT_NEAR(cam["parts"][0]["x_mm"].get<double>(), -300, 1e-9);
  EXPECT_FALSE(cam["parts"][0].contains("x"));
}

TEST_F(WebGatewayTest, LateJoinerGetsTheWholeStateFirst) {
  start_gateway();
  ASSERT_TRUE(publish_until(*referee_pub_, "referee.state", proto::encode(referee_state(1, 6, 10)),
                            [](const Json& s) { return s["referee"].is_object(); }));
  EventStreamReader late(http_port_);
  ASSERT_TRUE(wait_for([&] { return !late.events().empty(); }, 3s));
  auto first = late.events().front();
  ASSERT_EQ(first.event, "snapshot");
  Json snap = Json::parse(first.data);
  EXPECT_EQ(snap["referee"]["score"], 6);
  EXPECT_EQ(snap["commands_enabled"], true);
}

TEST_F(WebGatewayTest, BadMessagesAreCountedAndChangeNothing) {
  start_gateway();
  ASSERT_TRUE(publish_until(*referee_pub_, "referee.state", proto::encode(referee_state(1, 2, 10)),
                            [](const Json& s) { return s["referee"].is_object(); }));
  raf::send_topic_message(*referee_pub_, "referee.state", "{not json");
  Json wrong = proto::to_json_doc(referee_state(2, 99, 10));
  wrong["schema"] = "raf.clock.run/1";
  raf::send_topic_message(*referee_pub_, "referee.state", wrong.dump());
  Json missing = proto::to_json_doc(referee_state(3, 98, 10));
  missing.erase("score");
  missing["parts"][0]["x_mm"] = "left";
  raf::send_topic_message(*referee_pub_, "referee.state", missing.dump());
  send_datagram(std::string(3000, 'x'));
  send_datagram("{\"schema\": \"raf.clock.state/1\"}");
  ASSERT_TRUE(wait_for(
      [&] {
        Json h = get_json("/api/health");
        return h["sources"]["referee"]["bad"] == 3 && h["sources"]["clock_udp"]["bad"] == 2;
      },
      3s))
      << get_json("/api/health").dump();
  Json snap = get_json("/api/snapshot");
  EXPECT_EQ(snap["referee"]["score"], 2);
  EXPECT_TRUE(snap["clock"].is_null());
  EXPECT_FALSE(
      get_json("/api/health")["sources"]["referee"]["last_error"].get<std::string>().empty());
}

// What the ROUTER peer got within `timeout`, if anything.
std::optional<proto::CommandRequest> received(zmq::socket_t& router,
                                              std::chrono::milliseconds timeout,
                                              RouterRequest* from = nullptr) {
  auto req = recv_router_request(router, timeout);
  if (!req) return std::nullopt;
  if (from) *from = *req;
  auto decoded = proto::decode<proto::CommandRequest>(req->body);
  if (!decoded) return std::nullopt;
  return *decoded;
}

// Answers `request` as the service would: ok with `result`, or refused with `error`.
bool reply_to(zmq::socket_t& router, const RouterRequest& from,
              const proto::CommandRequest& request, const Json& result,
              const std::optional<std::string>& error = std::nullopt) {
  proto::CommandReply reply;
  reply.seq = 1;
  reply.stamp_ns = 1;
  reply.id = request.id;
  reply.ok = !error;
  if (error)
    reply.error = *error;
  else
    reply.result = result;
  return send_router_reply(router, from, proto::encode(reply));
}

TEST_F(WebGatewayTest, CommandsAreForwardedOnlyWithTheOperatorToken) {
  start_gateway();
  const std::string score =
      R"({"command": "score", "args": {"delta": 1, "reason": "missed placement"}})";

  auto none = post_command(score, std::nullopt);
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 403);
  EXPECT_NE(none->body.find("operator token"), std::string::npos);
  auto wrong = post_command(score, std::string("test-operator-token-1235"));
  ASSERT_TRUE(wrong);
  EXPECT_EQ(wrong->status, 403);
  EXPECT_FALSE(received(*referee_cmd_, 300ms)) << "a command without the token was forwarded";
  EXPECT_EQ(client().Get("/api/auth")->status, 403);

  // With the token: the ROUTER gets the request, and its reply comes back.
  std::optional<httplib::Result> answer;
  std::thread poster([&] { answer = post_command(score, std::string(kToken)); });
  RouterRequest from;
  auto got = received(*referee_cmd_, 3s, &from);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->command, "score");
  EXPECT_EQ(got->args["delta"], 1);
  EXPECT_EQ(got->args["reason"], "missed placement");
  ASSERT_TRUE(reply_to(*referee_cmd_, from, *got, {{"score", 4}}));
  poster.join();
  ASSERT_TRUE(answer && *answer);
  EXPECT_EQ((*answer)->status, 200);
  Json body = Json::parse((*answer)->body);
  EXPECT_EQ(body["ok"], true);
  EXPECT_EQ(body["reply"]["result"]["score"], 4);
  EXPECT_FALSE(received(*clock_cmd_, 100ms)) << "a referee command went to the clock";

  httplib::Headers auth{{"X-Raf-Token", kToken}};
  EXPECT_EQ(client().Get("/api/auth", auth)->status, 200);
}

// The big screen's standings: read from the referee's standings command
// (no token: nothing changes), the page served beside the others.
TEST_F(WebGatewayTest, StandingsComeFromTheRefereeAndThePageIsServed) {
  start_gateway();
  std::optional<httplib::Result> answer;
  std::thread getter([&] { answer = client().Get("/api/standings"); });
  RouterRequest from;
  auto got = received(*referee_cmd_, 3s, &from);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->command, "standings");
  const Json standings = {
      {"rounds", {1, 2, 3}},
      {"overall", {{{"rank", 1}, {"team", "alpha"}, {"name", "Team Alpha"}, {"score", 9}}}},
      {"per_round", Json::array()}};
  ASSERT_TRUE(reply_to(*referee_cmd_, from, *got, standings));
  getter.join();
  ASSERT_TRUE(answer && *answer);
  EXPECT_EQ((*answer)->status, 200);
  const Json body = Json::parse((*answer)->body);
  EXPECT_EQ(body["overall"][0]["team"], "alpha");
  EXPECT_EQ(body["overall"][0]["score"], 9);
  EXPECT_FALSE(received(*clock_cmd_, 100ms)) << "standings went to the clock";

  auto page = client().Get("/standings.html");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("standings.js"), std::string::npos);
  auto script = client().Get("/standings.js");
  ASSERT_TRUE(script);
  EXPECT_EQ(script->status, 200);
  EXPECT_NE(script->body.find("/api/standings"), std::string::npos);
}

TEST_F(WebGatewayTest, RunControlGoesToTheClockAndARefusalIsReported) {
  start_gateway();
  std::optional<httplib::Result> answer;
  std::thread poster(
      [&] { answer = post_command(R"({"command": "start_run"})", std::string(kToken)); });
  RouterRequest from;
  auto got = received(*clock_cmd_, 3s, &from);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->command, "start_run");
  ASSERT_TRUE(reply_to(*clock_cmd_, from, *got, {}, "no trial running"));
  poster.join();
  ASSERT_TRUE(answer && *answer);
  EXPECT_EQ((*answer)->status, 409);
  EXPECT_NE((*answer)->body.find("no trial running"), std::string::npos);

  // Nobody answers: a clear timeout, not a hang.
  auto silent = post_command(R"({"command": "stop_run"})", std::string(kToken));
  ASSERT_TRUE(silent);
  EXPECT_EQ(silent->status, 504);
  EXPECT_NE(silent->body.find("no reply"), std::string::npos);
}

TEST_F(WebGatewayTest, MalformedAndOversizedRequestsGetClearErrorsAndForwardNothing) {
  start_gateway();
  const std::optional<std::string> token = std::string(kToken);
  struct Case {
    std::string body;
    int status;
    std::string says;
  };
  for (const Case& c : std::vector<Case>{
           {"{\"command\": ", 400, "not valid JSON"},
           {"[1, 2]", 400, "expected a JSON object"},
           {R"({"command": "self_destruct"})", 400, "unknown command"},
           {R"({"command": "score", "args": {"delta": 1}})", 400, "args.reason"},
           {R"({"command": "score", "args": {"delta": 0, "reason": "x"}})", 400, "args.delta"},
           {R"({"command": "score", "args": {"delta": 1, "reason": "x", "as": "root"}})", 400,
            "args.as"},
           {R"({"command": "set_round", "args": {"round": 9}})", 400, "args.round"},
           {R"({"command": "status"})", 400, "needs a target"},
           {R"({"command": "start_run", "args": []})", 400, "args"},
       }) {
    auto res = post_command(c.body, token);
    ASSERT_TRUE(res) << c.body;
    EXPECT_EQ(res->status, c.status) << c.body;
    EXPECT_NE(res->body.find(c.says), std::string::npos) << c.body << " -> " << res->body;
  }
  auto type = post_command(R"({"command": "start_run"})", token, "text/plain");
  ASSERT_TRUE(type);
  EXPECT_EQ(type->status, 415);
  auto big = post_command("{\"command\": \"score\", \"args\": {\"delta\": 1, \"reason\": \"" +
                              std::string(20000, 'a') + "\"}}",
                          token);
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 413);
  EXPECT_NE(big->body.find("larger than 16384 bytes"), std::string::npos);
  EXPECT_FALSE(received(*referee_cmd_, 200ms));
  EXPECT_FALSE(received(*clock_cmd_, 50ms));
  auto unknown = client().Get("/api/bogus");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404);
  // Still serving after all that.
  EXPECT_EQ(get_json("/api/health")["ok"], true);
}

// Paths with bytes that are not UTF-8 are echoed in the error body: it must
// still be valid JSON, and raf-web must not abort (it did on GET /%ff).
TEST_F(WebGatewayTest, PathsThatAreNotUtf8GetA404AndServingGoesOn) {
  start_gateway();
  for (const char* path : {"/%ff", "/%c3%28", "/api/%ff", "/api/%fe%ff/x", "/%ff%ff%ff.html"}) {
    auto res = client().Get(path);
    ASSERT_TRUE(res) << path << ": no answer (raf-web died?)";
    EXPECT_EQ(res->status, 404) << path << " -> " << res->body;
    auto body = Json::parse(res->body, nullptr, false);
    EXPECT_TRUE(body.is_object()) << path << " -> " << res->body;
    EXPECT_EQ(body.value("ok", true), false) << res->body;
    EXPECT_NE(body.value("error", "").find("/"), std::string::npos) << res->body;
  }
  EXPECT_EQ(get_json("/api/health")["ok"], true);
}

TEST_F(WebGatewayTest, WithoutAConfiguredTokenEveryCommandIsRefused) {
  start_gateway({.with_token = false});
  auto res = post_command(R"({"command": "start_run"})", std::string(""));
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 403);
  EXPECT_NE(res->body.find("no operator token is configured"), std::string::npos);
  EXPECT_FALSE(received(*clock_cmd_, 300ms));
  EXPECT_EQ(get_json("/api/snapshot")["commands_enabled"], false);
}

// A referee whose command socket only admits listed CurveZMQ keys: raf-web
// gets through with its own key pair, and is refused without it.
class CurveReferee {
 public:
  explicit CurveReferee(const fs::path& dir, bool admit_web) {
    auto server = make_curve_keypair();
    auto web = make_curve_keypair();
    EXPECT_TRUE(server.ok() && web.ok());
    server_file = dir / "referee.key";
    web_file = dir / "web.key";
    EXPECT_TRUE(save_key_pair(server_file, *server).ok());
    EXPECT_TRUE(save_key_pair(web_file, *web).ok());
    CommandServerOptions o;
    o.bind = "tcp://127.0.0.1:0";
    auto stranger = make_curve_keypair();
    o.curve = CurveServerOptions{*server, {admit_web ? web->public_z85 : stranger->public_z85}, {}};
    auto created = CommandServer::create(ctx_, o);
    EXPECT_TRUE(created.ok());
    server_ = std::move(*created);
    thread_ = std::thread([this] {
      while (!stop_)
        server_->serve(50ms, [this](const proto::CommandRequest& r) {
          commands.push_back(r.command);
          auto reply = make_reply(r);
          reply.result = {{"score", 1}};
          return reply;
        });
    });
  }
  ~CurveReferee() {
    stop_ = true;
    thread_.join();
  }
  std::string endpoint() const { return server_->endpoint(); }
  fs::path server_file, web_file;
  std::vector<std::string> commands;  // written by the server thread, read after it stops

 private:
  zmq::context_t ctx_{1};
  std::unique_ptr<CommandServer> server_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

TEST_F(WebGatewayTest, CommandsReachACurveProtectedReferee) {
  auto dir = fs::temp_directory_path() / ("raf-web-curve-" + std::to_string(getpid()));
  fs::create_directories(dir);
  {
    auto referee = std::make_unique<CurveReferee>(dir, true);
    start_gateway({.web_overrides = {{"referee_cmd_connect", referee->endpoint()},
                                     {"curve_client_key", referee->web_file.string()},
                                     {"referee_server_key", referee->server_file.string()}}});
    auto res = post_command(R"({"command": "score", "args": {"delta": -1, "reason": "curve"}})",
                            std::string(kToken));
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200) << res->body;
    referee.reset();
  }
  {
    web_.reset();
    http_port_ = 0;
    fs::remove_all(config_dir_);
    CurveReferee referee(dir, false);
    start_gateway({.web_overrides = {{"referee_cmd_connect", referee.endpoint()},
                                     {"curve_client_key", referee.web_file.string()},
                                     {"referee_server_key", referee.server_file.string()}}});
    auto res = post_command(R"({"command": "score", "args": {"delta": -1, "reason": "curve"}})",
                            std::string(kToken));
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 504) << "an unlisted key must not get through: " << res->body;
  }
  fs::remove_all(dir);
}

TEST_F(WebGatewayTest, FieldIsServedToScaleFromTheConfig) {
  start_gateway();
  Json f = get_json("/api/field");
  auto field = load_json_file(RAF_SOURCE_DIR "/config/field.json");
  ASSERT_TRUE(field.ok());
  EXPECT_EQ(f["size_mm"], (*field)["size_mm"]);
  EXPECT_EQ(f["zones"].size(), (*field)["zones"].size());
  EXPECT_EQ(f["markers"].size(), (*field)["markers"].size());
  for (const auto& m : f["markers"]) {
    if (m["id"] == 13) {  // the floor marker at the origin: a 60 mm square
      EXPECT_NEAR(m["corners_xy_mm"][0][0].get<double>(), -30, 1e-6);
      EXPECT_NEAR(m["corners_xy_mm"][2][0].get<double>(), 30, 1e-6);
    }
    if (m["id"] == 54) {  // a wall marker facing -x: a 40 mm segment along y, seen from above
      EXPECT_NEAR(m["corners_xy_mm"][0][0].get<double>(), m["corners_xy_mm"][1][0].get<double>(),
                  1e-6);
      EXPECT_NEAR(
          std::abs(m["corners_xy_mm"][0][1].get<double>() - m["corners_xy_mm"][1][1].get<double>()),
          40, 1e-6);
    }
  }
  auto page = client().Get("/referee.html");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("referee.js"), std::string::npos);
}

TEST_F(WebGatewayTest, StopsWithinOneSecondWithAnOpenStream) {
  start_gateway();
  EventStreamReader stream(http_port_);
  ASSERT_TRUE(wait_for([&] { return !stream.events().empty(); }, 3s));
  const auto start = std::chrono::steady_clock::now();
  const int code = web_->stop(SIGTERM, 3s);
  const auto took = std::chrono::steady_clock::now() - start;
  EXPECT_EQ(code, 0) << "raf-web failed, or had to be killed (137)";
  EXPECT_LT(took, 1s);
}

// A raw TCP connection from a chosen loopback address (127.0.0.2 is another
// host as far as the server's per-client limit goes).
class RawConnection {
 public:
  RawConnection(const std::string& from, int port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in local{};
    local.sin_family = AF_INET;
    ::inet_pton(AF_INET, from.c_str(), &local.sin_addr);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&local), sizeof local);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(static_cast<std::uint16_t>(port));
    ::inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&to), sizeof to) == 0;
  }
  ~RawConnection() {
    if (fd_ >= 0) ::close(fd_);
  }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;
  bool connected() const { return connected_; }
  void send(const std::string& bytes) {
    (void)::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL);
  }
  // Everything until the peer closes or `timeout` passes.
  std::string read_all(std::chrono::milliseconds timeout) {
    std::string out;
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 20) <= 0) continue;
      char buf[4096];
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) {
        closed_ = true;
        break;
      }
      out.append(buf, static_cast<std::size_t>(n));
    }
    return out;
  }
  bool closed_by_peer() const { return closed_; }

 private:
  int fd_ = -1;
  bool connected_ = false;
  bool closed_ = false;
};

std::string health_over(const std::string& from, int port) {
  RawConnection c(from, port);
  c.send("GET /api/health HTTP/1.1\r\nHost: raf\r\nConnection: close\r\n\r\n");
  return c.read_all(3s);
}

// Idle connections, slow clients and event streams from one address took
// every thread of raf-web and /api/health stopped answering. Now: at most
// max_connections served, max_connections_per_client from one address,
// 503 past them, idle and slow connections closed, health always answered.
TEST_F(WebGatewayTest, ConnectionFloodsGet503AndTheHealthCheckStillAnswers) {
  start_gateway({.web_overrides = {{"max_connections", 16},
                                   {"max_connections_per_client", 8},
                                   {"max_event_streams", 4},
                                   {"idle_timeout_s", 1.0},
                                   {"request_timeout_s", 1.5}}});
  std::vector<std::unique_ptr<RawConnection>> flood;
  for (int i = 0; i < 150; ++i)
    flood.push_back(std::make_unique<RawConnection>("127.0.0.1", http_port_));
  for (int i = 0; i < 100; ++i) {  // slow: a request that never ends
    flood.push_back(std::make_unique<RawConnection>("127.0.0.1", http_port_));
    flood.back()->send("GET /index.html HTTP/1.1\r\nHost: x\r\nX-Slow: ");
  }
  for (int i = 0; i < 50; ++i) {  // event streams
    flood.push_back(std::make_unique<RawConnection>("127.0.0.1", http_port_));
    flood.back()->send("GET /events HTTP/1.1\r\nHost: x\r\n\r\n");
  }
  for (const auto& c : flood) ASSERT_TRUE(c->connected());

  // Another host's health check is served; so is the flooder's own, by the
  // doorman, while every connection of the flood is still open.
  for (const std::string from : {"127.0.0.2", "127.0.0.1"}) {
    const auto t = std::chrono::steady_clock::now();
    const std::string reply = health_over(from, http_port_);
    const auto took = std::chrono::steady_clock::now() - t;
    EXPECT_EQ(reply.rfind("HTTP/1.1 200", 0), 0u) << from << ": " << reply.substr(0, 200);
    EXPECT_NE(reply.find("\"ok\":true"), std::string::npos) << from;
    EXPECT_LT(took, 2s) << from;
  }
  // A connection past the per-client limit is told so.
  const std::string refused = flood[200]->read_all(3s);
  EXPECT_EQ(refused.rfind("HTTP/1.1 503", 0), 0u) << refused.substr(0, 200);
  EXPECT_NE(refused.find("Retry-After"), std::string::npos);
  EXPECT_NE(refused.find("too many connections"), std::string::npos);
  // An admitted idle connection is closed after idle_timeout_s, and a slow
  // one (another host trickling a header a byte every 200 ms) after
  // request_timeout_s, so neither holds a thread.
  std::vector<std::unique_ptr<RawConnection>> slow;
  for (int i = 0; i < 4; ++i) {
    slow.push_back(std::make_unique<RawConnection>("127.0.0.3", http_port_));
    slow.back()->send("GET /index.html HTTP/1.1\r\nHost: x\r\nX-Slow: ");
  }
  const auto trickle_from = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - trickle_from < 3s) {
    for (auto& c : slow) {
      c->send("a");
      c->read_all(std::chrono::milliseconds(50));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200 - 4 * 50));
  }
  int slow_closed = 0;
  for (auto& c : slow) slow_closed += c->closed_by_peer();
  EXPECT_EQ(slow_closed, 4) << "a request trickling in must not hold a thread";
  int closed = 0;
  for (int i = 0; i < 8; ++i) {
    flood[static_cast<std::size_t>(i)]->read_all(200ms);
    closed += flood[static_cast<std::size_t>(i)]->closed_by_peer();
  }
  EXPECT_EQ(closed, 8) << "idle connections must not hold a thread";
  flood.clear();
  // Afterwards everything is normal again.
  EXPECT_TRUE(wait_for([&] { return get_json("/api/health")["ok"] == true; }, 3s));
  const Json health = get_json("/api/health");
  EXPECT_GT(health["http"]["refused"].get<int>(), 200) << health.dump();
  // A new stream is admitted and served again. On a loaded machine the
  // flood's last slots may still be closing, so a stream refused (it ends
  // without an event) is opened again; one that never gets an event fails.
  bool served = false;
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (!served && std::chrono::steady_clock::now() < deadline) {
    EventStreamReader stream(http_port_);
    served = wait_for([&] { return !stream.events().empty() || stream.ended(); }, 3s) &&
             !stream.events().empty();
  }
  EXPECT_TRUE(served) << "no event stream served within 10 s of the flood's end";
}

}  // namespace
}  // namespace raf::test
