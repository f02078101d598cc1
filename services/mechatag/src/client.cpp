#include "raf/mechatag/client.hpp"

#include "raf/runtime.hpp"

namespace raf::mechatag {

MechaTagClient::MechaTagClient(const std::string& endpoint, std::string name,
                               const std::optional<CurveClientOptions>& curve)
    : socket_(ctx_, zmq::socket_type::dealer), name_(std::move(name)) {
  socket_.set(zmq::sockopt::linger, 0);
  if (curve) {
    socket_.set(zmq::sockopt::curve_serverkey, curve->server_public_z85);
    socket_.set(zmq::sockopt::curve_publickey, curve->client_keys.public_z85);
    socket_.set(zmq::sockopt::curve_secretkey, curve->client_keys.secret_z85);
  }
  socket_.connect(endpoint);
}

std::string MechaTagClient::send(proto::MechaTagRequest request) {
  request.seq = ++seq_;
  request.stamp_ns = wall_ns();
  if (request.request_id.empty()) request.request_id = name_ + "-" + std::to_string(seq_);
  send_raw(proto::encode(request));
  return request.request_id;
}

void MechaTagClient::send_raw(const std::string& body) {
  socket_.send(zmq::buffer(body), zmq::send_flags::none);
}

std::optional<proto::MechaTagReply> MechaTagClient::receive(std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        until - std::chrono::steady_clock::now());
    zmq::pollitem_t item{static_cast<void*>(socket_), 0, ZMQ_POLLIN, 0};
    zmq::poll(&item, 1, std::max(std::chrono::milliseconds(0), left));
    if (!(item.revents & ZMQ_POLLIN)) return std::nullopt;
    zmq::message_t m;
    if (!socket_.recv(m, zmq::recv_flags::dontwait)) continue;
    while (m.more()) {  // a single frame is expected; keep the last
      zmq::message_t next;
      if (!socket_.recv(next, zmq::recv_flags::none)) break;
      m = std::move(next);
    }
    auto reply = proto::decode<proto::MechaTagReply>(m.to_string());
    if (reply) return *reply;
    if (std::chrono::steady_clock::now() >= until) return std::nullopt;
  }
}

Result<proto::MechaTagReply> MechaTagClient::receive_for(const std::string& id,
                                                         std::chrono::milliseconds timeout) {
  if (auto it = pending_.find(id); it != pending_.end()) {
    auto r = it->second;
    pending_.erase(it);
    return r;
  }
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    auto r = receive(std::chrono::duration_cast<std::chrono::milliseconds>(
        until - std::chrono::steady_clock::now()));
    if (!r) break;
    if (r->request_id == id) return *r;
    pending_[r->request_id] = *r;
  }
  return make_error("no reply to " + id + " within " + std::to_string(timeout.count()) + " ms");
}

Result<proto::MechaTagReply> MechaTagClient::call(proto::MechaTagRequest request,
                                                  std::chrono::milliseconds timeout) {
  return receive_for(send(std::move(request)), timeout);
}

}  // namespace raf::mechatag
