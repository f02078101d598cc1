// raf.command.request/1 and raf.command.reply/1: operator commands to the
// referee's and the clock's ROUTER sockets.
#pragma once

#include "raf/proto/codec.hpp"

namespace raf::proto {

struct CommandRequest {
  static inline const SchemaId kSchema{"raf.command.request", 1};
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  std::string id;       // chosen by the client, echoed in the reply
  std::string command;  // e.g. "start_trial", "start_run", "score", "status"
  Json args = Json::object();
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(CommandRequest, seq, stamp_ns, id, command, args)

struct CommandReply {
  static inline const SchemaId kSchema{"raf.command.reply", 1};
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  std::string id;
  bool ok = false;
  std::optional<std::string> error;
  Json result = Json::object();
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(CommandReply, seq, stamp_ns, id, ok, error, result)

}  // namespace raf::proto
