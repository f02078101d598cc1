// raf-tap: subscribes to ZeroMQ publishers and writes every message as a JSON
// line {"recv_ns", "topic", "valid", "msg"} (the demo and tests record with it).
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>

#include "raf/proto/codec.hpp"
#include "raf/runtime.hpp"
#include "raf/zmq_util.hpp"

int main(int argc, char** argv) {
  CLI::App app{"Record ZeroMQ (topic, JSON) messages as JSON lines"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::vector<std::string> endpoints, topics;
  std::string out_path = "-";
  long max_count = 0;
  double duration_s = 0;
  app.add_option("--connect", endpoints, "Publisher endpoint(s), e.g. tcp://127.0.0.1:5552")
      ->required();
  app.add_option("--topic", topics, "Topic prefix(es) to subscribe to (default: all)");
  app.add_option("--out", out_path, "Output file, - for stdout")->capture_default_str();
  app.add_option("--count", max_count, "Stop after this many messages (0: no limit)");
  app.add_option("--duration", duration_s, "Stop after this many seconds (0: no limit)");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) return 2;
  raf::install_shutdown_handlers();

  zmq::context_t ctx;
  auto sub = raf::make_socket(ctx, zmq::socket_type::sub, raf::ZmqSettings{});
  if (topics.empty()) topics.push_back("");
  for (const auto& t : topics) sub.set(zmq::sockopt::subscribe, t);
  for (const auto& ep : endpoints) sub.connect(ep);

  std::ofstream file;
  if (out_path != "-") {
    file.open(out_path, std::ios::app);
    if (!file) {
      std::cerr << "raf-tap: cannot write " << out_path << "\n";
      return 1;
    }
  }
  std::ostream& out = out_path == "-" ? std::cout : file;
  const std::int64_t end_ns = duration_s > 0 ? raf::mono_ns() + std::int64_t(duration_s * 1e9) : 0;
  long count = 0;
  while (!raf::shutdown_requested() && (max_count == 0 || count < max_count) &&
         (end_ns == 0 || raf::mono_ns() < end_ns)) {
    auto r = raf::recv_topic_message(sub, std::chrono::milliseconds(100));
    if (r.status != raf::RecvStatus::Ok) continue;
    raf::proto::Json line = {{"recv_ns", raf::wall_ns()}, {"topic", r.message.topic}};
    auto msg = raf::proto::Json::parse(r.message.body, nullptr, false);
    line["valid"] = !msg.is_discarded();
    line["msg"] = msg.is_discarded() ? raf::proto::Json(r.message.body) : msg;
    out << line.dump() << "\n" << std::flush;
    ++count;
  }
  return 0;
}
