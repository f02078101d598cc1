#include "raf/clock/robot_protocol.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "raf/field.hpp"

namespace raf::clock {

namespace {

// Robots' clients differ: socat and netcat add a newline, some C code a NUL.
std::string_view trim(std::string_view s) {
  const char* space = " \t\r\n\v\f";
  auto is_space = [&](char c) {
    return c == '\0' || std::string_view(space).find(c) != std::string_view::npos;
  };
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

RequestKind classify(std::string_view r) {
  if (r == "IWP") return RequestKind::IWP;
  if (r == "OWP") return RequestKind::OWP;
  if (r == "MAP") return RequestKind::MAP;
  if (r == "MBP") return RequestKind::MBP;
  if (r == "CTL") return RequestKind::CTL;
  if (r == "PING") return RequestKind::PING;
  return RequestKind::Unknown;
}

}  // namespace

const char* to_string(RequestKind kind) {
  switch (kind) {
    case RequestKind::IWP:
      return "IWP";
    case RequestKind::OWP:
      return "OWP";
    case RequestKind::MAP:
      return "MAP";
    case RequestKind::MBP:
      return "MBP";
    case RequestKind::CTL:
      return "CTL";
    case RequestKind::PING:
      return "PING";
    case RequestKind::Unknown:
      return "unknown";
    case RequestKind::Oversized:
      return "oversized";
  }
  return "?";
}

std::string ctl_answer(double seconds_left) {
  const long s = std::max(0L, static_cast<long>(std::floor(seconds_left)));
  char buf[16];
  std::snprintf(buf, sizeof buf, "T%03ld", std::min(s, 999L));
  return buf;
}

RobotAnswer answer_robot(std::string_view request, const RobotView& view,
                         const RobotProtocolConfig& config, bool truncated) {
  if (truncated || request.size() > config.max_request_bytes)
    return {RequestKind::Oversized, config.unknown_answer};
  RequestKind kind = classify(trim(request));
  // The rules list the requests robots may make; the others are unknown.
  const auto& listed = config.requests;
  if (std::find(listed.begin(), listed.end(), to_string(kind)) == listed.end())
    kind = RequestKind::Unknown;
  switch (kind) {
    case RequestKind::Unknown:
    case RequestKind::Oversized:
      return {kind, config.unknown_answer};
    case RequestKind::PING:
      return {kind, "PONG"};
    default:
      break;
  }
  if (!view.run_active) return {kind, config.before_run_answer};
  switch (kind) {
    case RequestKind::IWP:
      return {kind, view.board.incoming};
    case RequestKind::OWP:
      return {kind, view.board.outgoing};
    case RequestKind::MAP:
      return {kind, view.board.machine_a};
    case RequestKind::MBP:
      return {kind, view.board.machine_b};
    default:
      return {kind, ctl_answer(view.seconds_left)};
  }
}

SlotLayout layout_from_field(const Field& field) {
  SlotLayout layout;
  auto outgoing = field.zones_of(ZoneKind::Outgoing);
  std::sort(outgoing.begin(), outgoing.end(),
            [](const Zone* a, const Zone* b) { return a->slot < b->slot; });
  if (!outgoing.empty()) {
    layout.outgoing.clear();
    for (const Zone* z : outgoing) layout.outgoing.push_back(z->name);
  }
  if (auto a = field.machine_slot_order.find("A"); a != field.machine_slot_order.end())
    layout.machine_a = a->second;
  if (auto b = field.machine_slot_order.find("B"); b != field.machine_slot_order.end())
    layout.machine_b = b->second;
  return layout;
}

std::string slot_letters(const std::vector<std::string>& zones,
                         const std::vector<proto::PartState>& parts, char empty) {
  std::string out;
  for (const auto& zone : zones) {
    char letter = empty;
    for (const auto& p : parts) {
      if (p.zone && *p.zone == zone && p.type.size() == 1) {
        letter = p.type[0];
        break;
      }
    }
    out += letter;
  }
  return out;
}

Board make_board(const std::string& incoming, const std::vector<proto::PartState>* parts,
                 const SlotLayout& layout, char empty) {
  static const std::vector<proto::PartState> none;
  const auto& ps = parts ? *parts : none;
  return {incoming, slot_letters(layout.outgoing, ps, empty),
          slot_letters(layout.machine_a, ps, empty), slot_letters(layout.machine_b, ps, empty)};
}

}  // namespace raf::clock
