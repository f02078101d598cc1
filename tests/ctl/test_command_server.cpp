// The shared command server on loopback: replies with the same id, error
// replies for malformed requests (the handler never sees them), and CurveZMQ
// with an allow-list enforced by the ZAP handler.
#include <gtest/gtest.h>

#include <unistd.h>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <thread>

#include "raf/command_server.hpp"
#include "raf/source_budget.hpp"

namespace {

using namespace std::chrono_literals;

// Runs a server on a free loopback port in a thread; counts handler calls.
class ServerFixture {
 public:
  explicit ServerFixture(std::optional<raf::CurveServerOptions> curve = {}) {
    raf::CommandServerOptions options;
    options.bind = "tcp://127.0.0.1:0";
    options.curve = std::move(curve);
    auto server = raf::CommandServer::create(ctx_, options);
    if (!server) throw std::runtime_error(server.error().message);
    server_ = std::move(*server);
    endpoint_ = server_->endpoint();
    thread_ = std::thread([this] {
      while (!stop_) {
        server_->serve(20ms, [this](const raf::proto::CommandRequest& req) {
          ++calls_;
          auto reply = raf::make_reply(req);
          if (req.command == "boom") throw std::runtime_error("exploded");
          reply.result = {{"echo", req.command}, {"calls", calls_.load()}};
          return reply;
        });
      }
    });
  }
  ~ServerFixture() {
    stop_ = true;
    thread_.join();
  }
  const std::string& endpoint() const { return endpoint_; }
  int calls() const { return calls_; }
  raf::CommandServerStats stats() const { return server_->stats(); }

 private:
  zmq::context_t ctx_;
  std::unique_ptr<raf::CommandServer> server_;
  std::string endpoint_;
  std::atomic<bool> stop_{false};
  std::atomic<int> calls_{0};
  std::thread thread_;
};

raf::proto::CommandRequest request(const std::string& id, const std::string& command) {
  raf::proto::CommandRequest r;
  r.id = id;
  r.command = command;
  return r;
}

// Sends raw bytes on a DEALER and returns the reply body (empty on timeout).
std::string send_raw(const std::string& endpoint, const std::string& bytes) {
  zmq::context_t ctx;
  auto s = raf::make_socket(ctx, zmq::socket_type::dealer, raf::ZmqSettings{});
  s.connect(endpoint);
  s.send(zmq::buffer(bytes), zmq::send_flags::none);
  zmq::pollitem_t item{s.handle(), 0, ZMQ_POLLIN, 0};
  if (zmq::poll(&item, 1, 2000ms) <= 0) return "";
  zmq::message_t msg;
  (void)s.recv(msg);
  return msg.to_string();
}

TEST(CommandServer, RepliesWithTheSameId) {
  ServerFixture server;
  auto reply = raf::send_command(server.endpoint(), request("abc-1", "status"), 2000ms);
  ASSERT_TRUE(reply) << reply.error().message;
  EXPECT_EQ(reply->id, "abc-1");
  EXPECT_TRUE(reply->ok);
  EXPECT_EQ(reply->result["echo"], "status");
  EXPECT_GE(reply->seq, 1u);
}

TEST(CommandServer, MalformedRequestsGetAnErrorAndNeverReachTheHandler) {
  ServerFixture server;
  const std::vector<std::string> bad = {
      "not json",
      "{}",
      R"({"schema":"raf.command.request/1","seq":1,"stamp_ns":1,"id":"x7"})",  // no command
      R"({"schema":"raf.detections/1","seq":1,"stamp_ns":1,"id":"x8","command":"a"})",
      std::string("\xff\xfe\x00", 3),
  };
  for (const auto& bytes : bad) {
    const auto body = send_raw(server.endpoint(), bytes);
    ASSERT_FALSE(body.empty()) << "no reply to " << bytes;
    auto reply = raf::proto::decode<raf::proto::CommandReply>(body);
    ASSERT_TRUE(reply) << body;
    EXPECT_FALSE(reply->ok);
    ASSERT_TRUE(reply->error.has_value());
    EXPECT_NE(reply->error->find("malformed"), std::string::npos) << *reply->error;
  }
  EXPECT_EQ(server.calls(), 0);
  EXPECT_EQ(server.stats().malformed, bad.size());
  // The id survives when the request has one, so the client can match it.
  auto body = send_raw(server.endpoint(),
                       R"({"schema":"raf.command.request/1","seq":1,"stamp_ns":1,"id":"x7"})");
  EXPECT_EQ(raf::proto::decode<raf::proto::CommandReply>(body)->id, "x7");
  // And it still serves good requests afterwards.
  auto reply = raf::send_command(server.endpoint(), request("ok-1", "status"), 2000ms);
  ASSERT_TRUE(reply) << reply.error().message;
  EXPECT_TRUE(reply->ok);
}

TEST(CommandServer, AThrowingHandlerGivesAnErrorReply) {
  ServerFixture server;
  auto reply = raf::send_command(server.endpoint(), request("b1", "boom"), 2000ms);
  ASSERT_TRUE(reply) << reply.error().message;
  EXPECT_FALSE(reply->ok);
  EXPECT_NE(reply->error.value_or("").find("exploded"), std::string::npos);
}

TEST(CommandServer, NoServerIsATimeoutError) {
  auto reply = raf::send_command("tcp://127.0.0.1:1", request("t1", "status"), 300ms);
  EXPECT_FALSE(reply);
}

TEST(CurveKeys, KeyPairsRoundTripThroughFiles) {
  auto keys = raf::make_curve_keypair();
  ASSERT_TRUE(keys) << keys.error().message;
  EXPECT_TRUE(raf::is_z85_key(keys->public_z85));
  const auto dir =
      std::filesystem::temp_directory_path() / ("raf-keys-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(raf::save_key_pair(dir / "op.key", *keys));
  auto loaded = raf::load_key_pair(dir / "op.key");
  ASSERT_TRUE(loaded) << loaded.error().message;
  EXPECT_EQ(loaded->public_z85, keys->public_z85);
  EXPECT_EQ(loaded->secret_z85, keys->secret_z85);
  auto pub = raf::load_public_keys(dir / "op.key");
  ASSERT_TRUE(pub);
  EXPECT_EQ(pub->at(0), keys->public_z85);
  { std::ofstream(dir / "bad.allow") << "# operators\nnot-a-key\n"; }
  auto bad = raf::load_public_keys(dir / "bad.allow");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("bad.allow:2"), std::string::npos) << bad.error().message;
  std::filesystem::remove_all(dir);
}

TEST(CommandServerCurve, AllowedKeyIsServedUnknownKeyIsRefused) {
  auto server_keys = raf::make_curve_keypair();
  auto operator_keys = raf::make_curve_keypair();
  auto stranger_keys = raf::make_curve_keypair();
  ASSERT_TRUE(server_keys && operator_keys && stranger_keys);
  ServerFixture server(raf::CurveServerOptions{*server_keys, {operator_keys->public_z85}, {}});

  auto ok = raf::send_command(server.endpoint(), request("c1", "status"), 2000ms,
                              raf::CurveClientOptions{*operator_keys, server_keys->public_z85});
  ASSERT_TRUE(ok) << ok.error().message;
  EXPECT_TRUE(ok->ok);
  EXPECT_EQ(server.calls(), 1);

  auto refused =
      raf::send_command(server.endpoint(), request("c2", "score"), 700ms,
                        raf::CurveClientOptions{*stranger_keys, server_keys->public_z85});
  EXPECT_FALSE(refused);
  auto plain = raf::send_command(server.endpoint(), request("c3", "score"), 500ms);
  EXPECT_FALSE(plain);
  EXPECT_EQ(server.calls(), 1);  // neither reached the handler
  EXPECT_GE(server.stats().denied, 1u);
}

}  // namespace

// A flood of requests is answered in bounded batches, so a service's loop
// gets back to its other sockets and timers between them.
TEST(CommandServer, ServeAnswersAtMostOneBatchPerCall) {
  zmq::context_t ctx;
  raf::CommandServerOptions options;
  options.bind = "tcp://127.0.0.1:0";
  auto server = raf::CommandServer::create(ctx, options);
  ASSERT_TRUE(server) << server.error().message;
  zmq::socket_t dealer(ctx, zmq::socket_type::dealer);
  dealer.set(zmq::sockopt::linger, 0);
  dealer.connect((*server)->endpoint());
  for (int i = 0; i < 40; ++i) {
    raf::proto::CommandRequest r;
    r.seq = static_cast<std::uint64_t>(i + 1);
    r.stamp_ns = 1;
    r.id = "r" + std::to_string(i);
    r.command = "status";
    dealer.send(zmq::buffer(raf::proto::encode(r)), zmq::send_flags::none);
  }
  auto handler = [](const raf::proto::CommandRequest& r) { return raf::make_reply(r); };
  // The first call waits for the first request; the rest are ready by then.
  std::this_thread::sleep_for(200ms);
  EXPECT_EQ((*server)->serve(1000ms, handler), raf::CommandServer::kDefaultBatch);
  EXPECT_EQ((*server)->serve(0ms, handler), raf::CommandServer::kDefaultBatch);
  EXPECT_EQ((*server)->serve(0ms, handler), 40 - 2 * raf::CommandServer::kDefaultBatch);
  EXPECT_EQ((*server)->serve(0ms, handler), 0);
}

// One address over its budget is refused; another address is not affected;
// the budget refills with time; the table of sources stays bounded.
TEST(SourceBudget, OneNoisyAddressDoesNotSpendAnothersBudget) {
  raf::SourceBudget budget(50, 100, 4);
  const std::int64_t t0 = 1'000'000'000;
  int allowed = 0;
  for (int i = 0; i < 1000; ++i) allowed += budget.allow("10.0.0.3", t0);
  EXPECT_EQ(allowed, 100);  // the burst
  EXPECT_TRUE(budget.allow("10.0.0.2", t0));
  EXPECT_FALSE(budget.allow("10.0.0.3", t0 + 10'000'000));  // 10 ms: half a request
  EXPECT_TRUE(budget.allow("10.0.0.3", t0 + 20'000'000));   // 20 ms: one
  for (int i = 0; i < 100; ++i) budget.allow("spoofed-" + std::to_string(i), t0 + 30'000'000);
  EXPECT_LE(budget.sources(), 4u);
  EXPECT_EQ(budget.refused(), 901u);
}
