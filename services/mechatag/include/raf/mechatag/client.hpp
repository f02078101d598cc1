// A small client for robot controllers: a DEALER socket; several requests
// may be in flight, replies are matched by request id.
#pragma once

#include <chrono>
#include <map>
#include <optional>
#include <string>
#include <zmq.hpp>

#include "raf/command_server.hpp"
#include "raf/proto/mechatag.hpp"
#include "raf/result.hpp"

namespace raf::mechatag {

class MechaTagClient {
 public:
  // `curve`: an operator's key, for the service's operators' endpoint
  // (configure is accepted only there); robots detect without one.
  explicit MechaTagClient(const std::string& endpoint, std::string name = "client",
                          const std::optional<CurveClientOptions>& curve = std::nullopt);

  // Sends a request (seq, stamp and, when empty, request_id are filled in);
  // returns its request id.
  std::string send(proto::MechaTagRequest request);
  // Sends bytes as they are (for tests of bad input).
  void send_raw(const std::string& body);
  // The next reply (in arrival order), or nullopt after `timeout`.
  std::optional<proto::MechaTagReply> receive(std::chrono::milliseconds timeout);
  // Sends and waits for the reply with the same id; other replies are kept
  // for later receive_for() calls.
  Result<proto::MechaTagReply> call(proto::MechaTagRequest request,
                                    std::chrono::milliseconds timeout);
  Result<proto::MechaTagReply> receive_for(const std::string& request_id,
                                           std::chrono::milliseconds timeout);

 private:
  zmq::context_t ctx_{1};
  zmq::socket_t socket_;
  std::string name_;
  std::uint64_t seq_ = 0;
  std::map<std::string, proto::MechaTagReply> pending_;
};

}  // namespace raf::mechatag
