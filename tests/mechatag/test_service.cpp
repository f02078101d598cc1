// raf-mechatag's server on loopback with real DEALER clients: interleaved
// requests from several clients matched by request id, busy and expired
// replies, and bad requests answered with errors while the service goes on.
#include <gtest/gtest.h>

#include <set>
#include <thread>
#include <tuple>

#include "raf/json_file.hpp"
#include "raf/mechatag/client.hpp"
#include "raf/mechatag/codec.hpp"
#include "raf/mechatag/server.hpp"
#include "raf/runtime.hpp"
#include "raf/sim/plate.hpp"

namespace {

using namespace raf;
using namespace std::chrono_literals;

struct Service {
  Json doc = *load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  std::unique_ptr<mechatag::MechaTagServer> server;
  explicit Service(std::size_t capacity) {
    auto config = *mechatag::parse_mechatag_config(doc, "mechatag.json");
    mechatag::ServerOptions o;
    o.bind = "tcp://127.0.0.1:*";
    o.queue_capacity = capacity;
    o.max_message_bytes = 4 * 1024 * 1024;
    o.configure_open = true;  // configure's keys: tests/auth
    auto camera = mechatag::make_grabber("sim:PBI", doc);
    EXPECT_TRUE(camera.ok());
    server = std::make_unique<mechatag::MechaTagServer>(o, config, std::move(*camera));
    EXPECT_TRUE(server->start().ok());
  }
  ~Service() { server->stop(); }
};

proto::ImagePayload plate_png(const Json& doc) {
  const auto g = *sim::PlateGeometry::from_config(doc);
  const auto img =
      sim::render_plate(g, *sim::PlateCase::parse("STI"), sim::PlateCamera{},
                        sim::PlatePose::from_angles({2, -1.5, 160}, 5, 0, 0), {2, 0, 0, 1});
  return mechatag::encode_image(img.image, "png");
}

proto::MechaTagRequest request(const std::string& op) {
  proto::MechaTagRequest r;
  r.op = op;
  return r;
}

TEST(MechaTagService, ConcurrentClientsGetTheirOwnReplies) {
  Service s(16);
  const auto image = plate_png(s.doc);
  std::vector<std::thread> clients;
  std::atomic<int> matched{0}, found{0};
  for (int c = 0; c < 3; ++c) {
    clients.emplace_back([&, c] {
      mechatag::MechaTagClient client(s.server->endpoint(), "arm" + std::to_string(c));
      std::vector<std::string> ids;
      for (int i = 0; i < 3; ++i) {
        auto req = request(i == 1 ? "status" : "detect_image");
        if (i != 1) req.image = image;
        ids.push_back(client.send(req));
      }
      ids.push_back(client.send(request("detect")));  // the service's own (sim) camera
      std::set<std::string> seen;
      for (std::size_t k = 0; k < ids.size(); ++k) {
        auto r = client.receive(20s);
        ASSERT_TRUE(r.has_value());
        EXPECT_EQ(r->status, "ok") << r->error.value_or("");
        EXPECT_TRUE(std::find(ids.begin(), ids.end(), r->request_id) != ids.end());
        seen.insert(r->request_id);
        if (r->result && r->result->found) ++found;
      }
      if (seen.size() == ids.size()) ++matched;
    });
  }
  for (auto& t : clients) t.join();
  EXPECT_EQ(matched.load(), 3);
  EXPECT_EQ(found.load(), 9);  // 2 images + 1 camera frame per client
}

TEST(MechaTagService, BusyAndExpired) {
  Service s(1);
  const auto image = plate_png(s.doc);
  mechatag::MechaTagClient client(s.server->endpoint(), "arm");
  auto past = request("detect_image");
  past.image = image;
  past.deadline_ns = wall_ns() - 1000000;
  const auto expired_id = client.send(past);
  std::vector<std::string> ids;
  for (int i = 0; i < 6; ++i) {
    auto r = request("detect_image");
    r.image = image;
    ids.push_back(client.send(r));
  }
  int busy = 0, ok = 0;
  bool expired = false;
  for (int i = 0; i < 7; ++i) {
    auto r = client.receive(30s);
    ASSERT_TRUE(r.has_value());
    if (r->request_id == expired_id) expired = r->status == "expired";
    busy += r->status == "busy";
    ok += r->status == "ok";
  }
  EXPECT_TRUE(expired);
  EXPECT_GE(busy, 1);
  EXPECT_GE(ok, 1);
  EXPECT_EQ(busy + ok, 6);
}

TEST(MechaTagService, BadRequestsGetErrorsAndTheServiceGoesOn) {
  Service s(4);
  mechatag::MechaTagClient client(s.server->endpoint(), "arm");
  auto expect_error = [&](const std::string& what) {
    auto r = client.receive(10s);
    ASSERT_TRUE(r.has_value()) << what;
    EXPECT_EQ(r->status, "error") << what;
    EXPECT_TRUE(r->error.has_value() && !r->error->empty()) << what;
  };
  client.send_raw("{not json");
  expect_error("malformed JSON");
  client.send_raw(
      R"({"schema":"raf.mechatag.request/1","seq":1,"stamp_ns":1,"request_id":"x","op":"dance"})");
  expect_error("unknown op");
  auto wrong = request("detect_image");
  wrong.image = proto::ImagePayload{"gray8", 100, 100, mechatag::base64_encode("abc")};
  client.send(wrong);
  expect_error("wrong size");
  auto garbage = request("detect_image");
  garbage.image = proto::ImagePayload{"png", 10, 10, mechatag::base64_encode("not a png at all")};
  client.send(garbage);
  expect_error("not an image");
  client.send_raw(std::string(5 * 1024 * 1024, ' '));
  expect_error("oversized");
  auto conf = request("configure");
  conf.config = {{"no_such_parameter", 1}};
  client.send(conf);
  expect_error("unknown parameter");
  auto good = client.call(request("status"), 5s);
  ASSERT_TRUE(good.ok());
  EXPECT_EQ(good->status, "ok");
  EXPECT_GE(good->info.value("errors", 0), 6);
  conf.config = {{"threshold_step", 10}};
  auto changed = client.call(conf, 5s);
  ASSERT_TRUE(changed.ok());
  EXPECT_EQ(changed->info["detector"]["threshold_step"], 10);
}

}  // namespace

namespace {

// services.json's mechatag section and zmq: a wrong type aborted the service
// (queue_capacity "8") and nonsense was taken (queue_capacity -1); now each is
// an error naming its key (the main exits 2).
TEST(MechaTagServiceConfig, WrongTypesAndOutOfRangeValuesNameTheKey) {
  auto base = raf::load_json_file(std::string(RAF_SOURCE_DIR) + "/config/services.json");
  ASSERT_TRUE(base);
  auto shipped = mechatag::parse_service_section(*base);
  ASSERT_TRUE(shipped) << shipped.error().message;
  EXPECT_EQ(shipped->options.queue_capacity, 8u);
  for (const auto& [section, key, value, says] :
       std::vector<std::tuple<std::string, std::string, raf::Json, std::string>>{
           {"mechatag", "queue_capacity", "8", "mechatag.queue_capacity: expected an integer"},
           {"mechatag", "queue_capacity", -1, "mechatag.queue_capacity: must be 1..1024"},
           {"mechatag", "queue_capacity", 4294967304LL, "mechatag.queue_capacity: must be"},
           {"mechatag", "queue_budget_bytes", 1.5,
            "mechatag.queue_budget_bytes: expected an integer"},
           {"mechatag", "router_bind", 5571, "mechatag.router_bind: expected a string"},
           {"mechatag", "camera", false, "mechatag.camera: expected a string"},
           {"zmq", "max_message_bytes", "8M", "zmq.max_message_bytes: expected an integer"},
           {"zmq", "rcvhwm", 0, "zmq.rcvhwm: must be 1..1000000"},
       }) {
    raf::Json doc = *base;
    doc[section][key] = value;
    auto r = mechatag::parse_service_section(doc);
    ASSERT_FALSE(r) << section << "." << key;
    EXPECT_NE(r.error().message.find(says), std::string::npos) << r.error().message;
  }
}

}  // namespace
