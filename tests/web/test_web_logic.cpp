// The web view's pure parts: SSE framing and fan-out, the live view, command
// validation and the token check, the config.
#include <gtest/gtest.h>

#include "raf/web/commands.hpp"
#include "raf/web/live_view.hpp"
#include "raf/web/sse.hpp"
#include "raf/web/web_config.hpp"

namespace raf::web {
namespace {

using namespace std::chrono_literals;
constexpr std::int64_t kS = 1'000'000'000;

TEST(Sse, FramesEventIdAndOneDataLinePerPayloadLine) {
  EXPECT_EQ(format_sse({"referee", 7, "{\"a\":1}"}), "event: referee\nid: 7\ndata: {\"a\":1}\n\n");
  EXPECT_EQ(format_sse({"x", 1, "a\nb\r\nc"}), "event: x\nid: 1\ndata: a\ndata: b\ndata: c\n\n");
  // A line break in the event name cannot start a new field.
  EXPECT_EQ(format_sse({"a\nid: 9", 2, ""}), "event: a id: 9\nid: 2\ndata: \n\n");
  EXPECT_EQ(format_sse_comment("keep-alive"), ": keep-alive\n\n");
  EXPECT_EQ(format_sse_retry(1500ms), "retry: 1500\n\n");
}

TEST(SseHub, SnapshotFirstThenNumberedUpdatesToEveryStream) {
  SseHub hub(2);
  hub.publish({"status", 0, "old"});
  auto a = hub.subscribe({"snapshot", 0, "s"});
  auto b = hub.subscribe({"snapshot", 0, "s"});
  ASSERT_TRUE(a && b);
  EXPECT_EQ(hub.subscribe({"snapshot", 0, "s"}), nullptr) << "a third stream beyond max_streams";
  hub.publish({"referee", 0, "r"});
  auto batch = a->wait(10ms);
  ASSERT_EQ(batch.messages.size(), 2u);
  EXPECT_EQ(batch.messages[0].event, "snapshot");
  EXPECT_EQ(batch.messages[0].id, 1u);  // the id of the last message it already reflects
  EXPECT_EQ(batch.messages[1].id, 2u);
  EXPECT_EQ(b->wait(10ms).messages.size(), 2u);
  hub.unsubscribe(b);
  EXPECT_NE(hub.subscribe({"snapshot", 0, "s"}), nullptr);
  hub.close();
  EXPECT_TRUE(a->wait(1000ms).closed);
}

TEST(SseHub, ASlowStreamIsResynchronisedInsteadOfGrowing) {
  SseHub hub(1, 4);
  auto sub = hub.subscribe({"snapshot", 0, ""});
  for (int i = 0; i < 10; ++i) hub.publish({"camera", 0, std::to_string(i)});
  auto batch = sub->wait(10ms);
  EXPECT_TRUE(batch.resync);
  EXPECT_LE(batch.messages.size(), 4u);
  EXPECT_FALSE(sub->wait(10ms).resync);
}

proto::ClockRun clock_run(std::uint64_t seq, const std::string& event, double elapsed) {
  proto::ClockRun r;
  r.seq = seq;
  r.event = event;
  r.round = 2;
  r.run = 1;
  r.trial_elapsed_s = elapsed;
  r.run_time_s = elapsed - 10;
  return r;
}

TEST(LiveView, ClockDatagramWinsWhileFreshThenClockRunTakesOver) {
  LiveView view({.trial_duration_s = 600});
  auto u = view.on_clock_run(clock_run(1, "run_started", 10), 0);
  ASSERT_EQ(u.size(), 2u);  // the clock and a log entry
  EXPECT_EQ(u[1].event, "event");
  EXPECT_EQ(view.snapshot(0)["clock"]["trial_left_s"], 590.0);
  proto::ClockState st;
  st.seq = 1;
  st.trial_left_s = 123;
  st.run_active = true;
  view.on_clock_state(st, 1 * kS);
  view.on_clock_run(clock_run(2, "tick", 20), 2 * kS);  // datagram 1 s old: keeps its time
  EXPECT_EQ(view.snapshot(2 * kS)["clock"]["trial_left_s"], 123.0);
  view.on_clock_run(clock_run(3, "tick", 30), 4 * kS);  // 3 s old: stale
  EXPECT_EQ(view.snapshot(4 * kS)["clock"]["trial_left_s"], 570.0);
  EXPECT_EQ(view.snapshot(4 * kS)["clock"]["source"], "zmq");
  view.on_clock_run(clock_run(4, "run_stopped", 31), 5 * kS);
  EXPECT_EQ(view.snapshot(5 * kS)["clock"]["run_active"], false);
  EXPECT_EQ(view.snapshot(5 * kS)["events"].size(), 2u) << "ticks are not logged";
}

TEST(LiveView, SequenceGapsAreCountedAndARestartIsNotAGap) {
  LiveView view;
  proto::RefereeState s;
  for (std::uint64_t seq : {1, 2, 5, 6, 1, 2}) {
    s.seq = seq;
    view.on_referee_state(s, 0);
  }
  EXPECT_EQ(view.health(Source::Referee).gaps, 2u);
  EXPECT_EQ(view.health(Source::Referee).messages, 6u);
}

TEST(LiveView, CameraUpdatesAreRateLimitedButTheLastOneIsDelivered) {
  LiveView view({.camera_rate_hz = 10});
  proto::Detections d;
  int sent = 0;
  for (int i = 0; i < 10; ++i) {  // 100 Hz for 0.1 s
    d.seq = static_cast<std::uint64_t>(i + 1);
    d.frame = i;
    sent += static_cast<int>(view.on_detections(d, i * kS / 100).size());
  }
  EXPECT_EQ(sent, 1);
  auto late = view.tick(kS / 5);
  ASSERT_EQ(late.size(), 1u);
  EXPECT_EQ(late[0].data["frame"], 9);
  EXPECT_TRUE(view.tick(kS).empty()) << "nothing new to send";
}

TEST(LiveView, EventLogKeepsTheNewest) {
  LiveView view({.event_log_size = 3});
  proto::RefereeEvent e;
  for (int i = 1; i <= 5; ++i) {
    e.seq = static_cast<std::uint64_t>(i);
    e.points = i;
    view.on_referee_event(e, 0);
  }
  auto events = view.snapshot(0)["events"];
  ASSERT_EQ(events.size(), 3u);
  EXPECT_EQ(events[0]["points"], 3);
  EXPECT_EQ(events[2]["points"], 5);
}

TEST(LiveView, BadMessagesAreCountedOnly) {
  LiveView view;
  view.on_bad_message(Source::Camera, "parts[0].x: bad");
  EXPECT_EQ(view.health(Source::Camera).bad, 1u);
  EXPECT_EQ(view.health(Source::Camera).messages, 0u);
  EXPECT_TRUE(view.snapshot(0)["camera"].is_null());
  EXPECT_EQ(view.status(0)["sources"]["camera"]["last_error"], "parts[0].x: bad");
}

TEST(CameraViewDirection, FromTheRodriguesVector) {
  auto down = camera_view_direction({M_PI, 0, 0});
  EXPECT_NEAR(down[2], -1, 1e-9);
  auto ahead = camera_view_direction({0, 0, 0});
  EXPECT_NEAR(ahead[2], 1, 1e-9);
  // Rotation of +90 deg about x: camera z axis = R^T e_z = (0, 1, 0)... row 2 of Rx(90) is (0, 1,
  // 0).
  auto tilted = camera_view_direction({M_PI / 2, 0, 0});
  EXPECT_NEAR(tilted[1], 1, 1e-9);
  EXPECT_NEAR(tilted[2], 0, 1e-9);
}

TEST(Token, MatchesOnlyTheConfiguredToken) {
  EXPECT_TRUE(token_matches("abc123", "abc123"));
  EXPECT_FALSE(token_matches("abc123", "abc124"));
  EXPECT_FALSE(token_matches("abc123", "abc12"));
  EXPECT_FALSE(token_matches("abc123", "abc1234"));
  EXPECT_FALSE(token_matches("abc123", ""));
  EXPECT_FALSE(token_matches("", "")) << "no configured token never matches";
  EXPECT_EQ(token_from_file_text("  tok en\n").value(), "tok en");
  const auto empty = token_from_file_text(" \n\t");
  ASSERT_FALSE(empty);
  EXPECT_EQ(empty.error().code, ErrorCode::Config);
}

TEST(Commands, RoutesEachKnownCommandToItsService) {
  auto score =
      parse_command_body(R"({"command": "score", "args": {"delta": -1, "reason": "hand"}})");
  ASSERT_TRUE(score) << score.error().message;
  EXPECT_EQ(score->target, CommandTarget::Referee);
  EXPECT_EQ(score->request.args["delta"], -1);
  auto run = parse_command_body(R"({"command": "start_run"})");
  ASSERT_TRUE(run) << run.error().message;
  EXPECT_EQ(run->target, CommandTarget::Clock);
  auto status = parse_command_body(R"({"command": "status", "target": "clock"})");
  ASSERT_TRUE(status) << status.error().message;
  EXPECT_EQ(status->target, CommandTarget::Clock);
  auto round = parse_command_body(R"({"command": "set_round", "args": {"round": 3}})");
  ASSERT_TRUE(round) << round.error().message;
}

TEST(Commands, ARefusalsCodeGivesItsHttpStatus) {
  auto unknown = parse_command_body(R"({"command": "launch"})");
  ASSERT_FALSE(unknown);
  EXPECT_EQ(http_status(unknown.error().code), 400);
  EXPECT_EQ(http_status(ErrorCode::Refused), 403);
  EXPECT_EQ(http_status(ErrorCode::NotFound), 404);
  EXPECT_EQ(http_status(ErrorCode::TooLarge), 413);
  EXPECT_EQ(http_status(ErrorCode::Unavailable), 503);
  EXPECT_EQ(http_status(ErrorCode::Config), 500);
}

TEST(Commands, RefusesWhatIsNotExactlyRight) {
  auto error_of = [](const std::string& body) {
    auto r = parse_command_body(body);
    return r ? std::string("accepted") : r.error().message;
  };
  EXPECT_EQ(error_of("nope"), "body: not valid JSON");
  EXPECT_EQ(error_of("{}"), "command: missing (a string, e.g. \"start_run\")");
  EXPECT_EQ(error_of(R"({"command": "score", "args": {"delta": 1.5, "reason": "x"}})"),
            "args.delta: must be an integer");
  EXPECT_EQ(error_of(R"({"command": "score", "args": {"delta": 11, "reason": "x"}})"),
            "args.delta: must be a non-zero integer within +-10");
  EXPECT_EQ(error_of(R"({"command": "score", "args": {"delta": 1, "reason": "   "}})"),
            "args.reason: must not be empty");
  EXPECT_EQ(error_of(R"({"command": "score", "target": "clock", "args": {}})").substr(0, 25),
            "command: unknown command ");
  EXPECT_EQ(error_of(R"({"command": "start_run", "extra": 1})"),
            "extra: unknown field (expected command, args, target)");
  EXPECT_EQ(error_of(R"({"command": "start_run", "target": "mars"})"),
            "target: must be \"referee\" or \"clock\"");
  EXPECT_EQ(error_of(R"({"command": 5})"), "command: missing (a string, e.g. \"start_run\")");
}

TEST(WebConfig, EndpointsDefaultToTheServicesOwnBindsOnLoopback) {
  Json services = {
      {"referee", {{"pub_bind", "tcp://*:5552"}, {"cmd_bind", "tcp://*:5553"}}},
      {"clock",
       {{"pub_bind", "tcp://*:5561"},
        {"cmd_bind", "tcp://*:5562"},
        {"broadcast", {{"mode", "multicast"}, {"address", "239.1.2.3"}, {"port", 44833}}}}},
      {"camera", {{"pub_bind", "tcp://10.0.0.5:5551"}}},
      {"web", {{"http_port", 8080}, {"referee_connect", "tcp://ref.local:5552"}}}};
  raf::Rules rules;
  rules.trial_duration_s = 480;
  auto c = parse_web_config(services, rules);
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_EQ(c->referee_connect, "tcp://ref.local:5552");
  EXPECT_EQ(c->referee_cmd_connect, "tcp://127.0.0.1:5553");
  EXPECT_EQ(c->clock_connect, "tcp://127.0.0.1:5561");
  EXPECT_EQ(c->camera_connect, "tcp://10.0.0.5:5551");
  EXPECT_EQ(c->clock_udp_port, 44833);
  EXPECT_EQ(c->clock_udp_group, "239.1.2.3");
  EXPECT_EQ(c->trial_duration_s, 480);
}

TEST(WebConfig, TheServersKeysDefaultToTheServicesOwnKeyFiles) {
  // Each service names its key file its own way (the referee curve_server_key,
  // the clock curve_server_keys): raf-web reads each under its own name.
  Json services = {{"referee", {{"curve_server_key", "keys/referee.key"}}},
                   {"clock", {{"curve_server_keys", "keys/clock.key"}}},
                   {"web", Json::object()}};
  auto c = parse_web_config(services);
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_EQ(c->referee_server_key, "keys/referee.key");
  EXPECT_EQ(c->clock_server_key, "keys/clock.key");
}

TEST(WebConfig, ABadValueNamesItsKey) {
  auto port = parse_web_config({{"web", {{"http_port", 70000}}}});
  ASSERT_FALSE(port.ok());
  EXPECT_EQ(port.error().message, "services.json: web.http_port: must be 1..65535");
  auto type = parse_web_config({{"web", {{"heartbeat_s", "fast"}}}});
  ASSERT_FALSE(type.ok());
  EXPECT_EQ(type.error().message, "services.json: web.heartbeat_s: expected a number, got string");
  EXPECT_FALSE(parse_web_config({{"camera", {}}}).ok());
  // Wrong types and nonsense, each named (a wrong type used to abort).
  for (const auto& [web, says] : std::vector<std::pair<Json, std::string>>{
           {{{"max_connections", "64"}}, "web.max_connections: expected an integer, got string"},
           {{{"max_connections", 8}},
            "web.max_connections: must be at least web.max_event_streams"},
           {{{"max_event_streams", 4294967297LL}}, "web.max_event_streams: integer"},
           {{{"idle_timeout_s", 1e308}}, "web.idle_timeout_s: must be 0.1..300"},
           {{{"request_timeout_s", 0}}, "web.request_timeout_s: must be 0.1..300"},
           {{{"heartbeat_s", 1e308}}, "web.heartbeat_s: must be > 0 and at most 1e6"},
           {{{"token_file", 5}}, "web.token_file: expected a string"},
       }) {
    auto bad = parse_web_config({{"web", web}});
    ASSERT_FALSE(bad.ok()) << web.dump();
    EXPECT_NE(bad.error().message.find(says), std::string::npos) << bad.error().message;
  }
}

}  // namespace
}  // namespace raf::web
