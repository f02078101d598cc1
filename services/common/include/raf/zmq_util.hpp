// ZeroMQ helpers shared by all services: configured sockets (bounded message
// size, linger 0, reconnect back-off) and the two-frame (topic, JSON) message.
#pragma once

#include <chrono>
#include <optional>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "raf/json_file.hpp"

namespace raf {

struct ZmqSettings {
  std::int64_t max_message_bytes = 8 * 1024 * 1024;
  int reconnect_ivl_ms = 100;
  int reconnect_ivl_max_ms = 2000;
  int sndhwm = 1000;
  int rcvhwm = 1000;

  // From the "zmq" object of services.json (null: all defaults); missing
  // keys keep the defaults; a wrong type or a value out of range is an error
  // naming the key ("zmq.max_message_bytes: expected an integer, got string").
  static Result<ZmqSettings> parse(const Json& zmq);
};

// A socket with the settings applied (linger 0 so a stop never hangs).
zmq::socket_t make_socket(zmq::context_t& ctx, zmq::socket_type type, const ZmqSettings& s);

struct TopicMessage {
  std::string topic;
  std::string body;
};

// Sends topic + body as two frames without blocking; false if it would block.
bool send_topic_message(zmq::socket_t& socket, const std::string& topic, const std::string& body);

// Why a receive returned no message.
enum class RecvStatus { Ok, Timeout, BadFrames };

struct Received {
  RecvStatus status = RecvStatus::Timeout;
  TopicMessage message;
  std::size_t frames = 0;
};

// Waits up to `timeout` for one two-frame message; other frame counts are
// drained and reported as BadFrames (never thrown).
Received recv_topic_message(zmq::socket_t& socket, std::chrono::milliseconds timeout);

// A request on a ROUTER socket: the peer's routing id, and the body (the last
// frame; an empty delimiter frame from a REQ peer is kept so that the reply
// can be routed back the same way).
struct RouterRequest {
  std::string routing_id;
  bool has_delimiter = false;
  std::string body;
  // The peer's name as the ZAP handler authenticated it (ZeroMQ's "User-Id"
  // property); empty on a connection without authentication.
  std::string user_id;
};

std::optional<RouterRequest> recv_router_request(zmq::socket_t& socket,
                                                 std::chrono::milliseconds timeout);
bool send_router_reply(zmq::socket_t& socket, const RouterRequest& to, const std::string& body);

}  // namespace raf
