#include "raf/zmq_util.hpp"

#include <set>

namespace raf {

namespace {

// One integer setting of the "zmq" object, type- and range-checked.
template <class T>
void read_setting(const Json& zmq, const char* key, std::int64_t lo, std::int64_t hi, T& out) {
  if (!zmq.contains(key)) return;
  const Json& v = zmq.at(key);
  if (!v.is_number_integer())
    throw KeyError{std::string("zmq.") + key,
                   std::string("expected an integer, got ") + v.type_name()};
  auto value = json_integer_in(v, lo, hi);
  if (!value)
    throw KeyError{std::string("zmq.") + key, "must be " + std::to_string(lo) + ".." +
                                                  std::to_string(hi) + ", got " + v.dump()};
  out = static_cast<T>(*value);
}

}  // namespace

Result<ZmqSettings> ZmqSettings::parse(const Json& zmq) {
  ZmqSettings s;
  if (zmq.is_null()) return s;
  if (!zmq.is_object()) return make_error("zmq: expected an object");
  for (const auto& [key, value] : zmq.items()) {
    (void)value;
    static const std::set<std::string> known = {"max_message_bytes", "reconnect_ivl_ms",
                                                "reconnect_ivl_max_ms", "sndhwm", "rcvhwm"};
    if (!known.count(key)) return make_error("zmq." + key + ": unknown key");
  }
  try {
    read_setting(zmq, "max_message_bytes", 1024, std::int64_t{1} << 30, s.max_message_bytes);
    read_setting(zmq, "reconnect_ivl_ms", 1, 60'000, s.reconnect_ivl_ms);
    read_setting(zmq, "reconnect_ivl_max_ms", 0, 600'000, s.reconnect_ivl_max_ms);
    read_setting(zmq, "sndhwm", 1, 1'000'000, s.sndhwm);
    read_setting(zmq, "rcvhwm", 1, 1'000'000, s.rcvhwm);
  } catch (const KeyError& e) {
    return make_error(e.key + ": " + e.reason);
  }
  return s;
}

zmq::socket_t make_socket(zmq::context_t& ctx, zmq::socket_type type, const ZmqSettings& s) {
  zmq::socket_t socket(ctx, type);
  socket.set(zmq::sockopt::linger, 0);
  socket.set(zmq::sockopt::maxmsgsize, s.max_message_bytes);
  socket.set(zmq::sockopt::reconnect_ivl, s.reconnect_ivl_ms);
  socket.set(zmq::sockopt::reconnect_ivl_max, s.reconnect_ivl_max_ms);
  socket.set(zmq::sockopt::sndhwm, s.sndhwm);
  socket.set(zmq::sockopt::rcvhwm, s.rcvhwm);
  return socket;
}

bool send_topic_message(zmq::socket_t& socket, const std::string& topic, const std::string& body) {
  auto first =
      socket.send(zmq::buffer(topic), zmq::send_flags::sndmore | zmq::send_flags::dontwait);
  if (!first) return false;
  return socket.send(zmq::buffer(body), zmq::send_flags::dontwait).has_value();
}

namespace {

bool wait_readable(zmq::socket_t& socket, std::chrono::milliseconds timeout) {
  zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
  return zmq::poll(&item, 1, timeout) > 0;
}

// Reads every frame of one message (a message is delivered whole or not at
// all); `user_id`, when given, gets the connection's authenticated name.
std::vector<std::string> recv_all_frames(zmq::socket_t& socket, std::string* user_id = nullptr) {
  std::vector<std::string> frames;
  do {
    zmq::message_t msg;
    if (!socket.recv(msg, zmq::recv_flags::dontwait)) break;
    // A ROUTER makes the routing id frame itself, without the connection's
    // properties: the peer's own frames carry them.
    if (user_id) {
      const char* name = zmq_msg_gets(msg.handle(), "User-Id");
      if (name && *name) *user_id = name;
    }
    frames.emplace_back(msg.to_string());
  } while (socket.get(zmq::sockopt::rcvmore));
  return frames;
}

}  // namespace

Received recv_topic_message(zmq::socket_t& socket, std::chrono::milliseconds timeout) {
  Received r;
  if (!wait_readable(socket, timeout)) return r;
  auto frames = recv_all_frames(socket);
  r.frames = frames.size();
  if (frames.size() != 2) {
    r.status = frames.empty() ? RecvStatus::Timeout : RecvStatus::BadFrames;
    return r;
  }
  r.status = RecvStatus::Ok;
  r.message = {std::move(frames[0]), std::move(frames[1])};
  return r;
}

std::optional<RouterRequest> recv_router_request(zmq::socket_t& socket,
                                                 std::chrono::milliseconds timeout) {
  if (!wait_readable(socket, timeout)) return std::nullopt;
  RouterRequest req;
  auto frames = recv_all_frames(socket, &req.user_id);
  if (frames.size() < 2) return std::nullopt;
  req.routing_id = frames.front();
  req.has_delimiter = frames.size() >= 3 && frames[1].empty();
  req.body = frames.back();
  return req;
}

bool send_router_reply(zmq::socket_t& socket, const RouterRequest& to, const std::string& body) {
  const auto more = zmq::send_flags::sndmore | zmq::send_flags::dontwait;
  if (!socket.send(zmq::buffer(to.routing_id), more)) return false;
  if (to.has_delimiter && !socket.send(zmq::const_buffer("", 0), more)) return false;
  return socket.send(zmq::buffer(body), zmq::send_flags::dontwait).has_value();
}

}  // namespace raf
