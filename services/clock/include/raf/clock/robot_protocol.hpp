// The robots' UDP protocol (rules, chapter 6) as a pure function of one
// request and what the clock knows: plain ASCII in, plain ASCII out.
//
//   IWP  -> the incoming warehouse draw, e.g. "BGGR"
//   OWP  -> the outgoing warehouse slots 1..4, "X" for an empty one
//   MAP  -> machine A slots (upper in, upper out, lower in, lower out)
//   MBP  -> machine B slots, same order
//   CTL  -> "Txxx", whole seconds left in the trial
//   PING -> "PONG", always (a liveness check, also before the run starts)
// Any valid request other than PING while no run is running -> "STOP".
// Anything else (unknown, empty, oversized) -> the error answer ("ERR").
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "raf/clock/config.hpp"
#include "raf/proto/referee.hpp"

namespace raf {
struct Field;
}

namespace raf::clock {

enum class RequestKind { IWP, OWP, MAP, MBP, CTL, PING, Unknown, Oversized };
const char* to_string(RequestKind kind);

// Four letters per place, from the live part positions.
struct Board {
  std::string incoming;   // IWP: the draw
  std::string outgoing;   // OWP
  std::string machine_a;  // MAP
  std::string machine_b;  // MBP
};

struct RobotView {
  bool run_active = false;
  double seconds_left = 0;
  Board board;
};

struct RobotAnswer {
  RequestKind kind = RequestKind::Unknown;
  std::string text;
  bool is_error() const { return kind == RequestKind::Unknown || kind == RequestKind::Oversized; }
};

// `truncated`: the datagram was larger than the receive buffer.
RobotAnswer answer_robot(std::string_view request, const RobotView& view,
                         const RobotProtocolConfig& config, bool truncated = false);

// "T600", "T045": whole seconds left (rounded down), never negative.
std::string ctl_answer(double seconds_left);

// The zone names, in protocol order, of the places the robots can ask about.
struct SlotLayout {
  std::vector<std::string> outgoing{"out1", "out2", "out3", "out4"};
  std::vector<std::string> machine_a{"A1_in", "A1_out", "A2_in", "A2_out"};
  std::vector<std::string> machine_b{"B1_in", "B1_out", "B2_in", "B2_out"};
};
// From field.json: outgoing zones by slot, machine_slot_order for A and B.
SlotLayout layout_from_field(const Field& field);

// One letter per zone: the type of the part the referee has in it, else `empty`.
std::string slot_letters(const std::vector<std::string>& zones,
                         const std::vector<proto::PartState>& parts, char empty);

// The board from the draw and the referee's parts (no referee state: every
// slot empty).
Board make_board(const std::string& incoming, const std::vector<proto::PartState>* parts,
                 const SlotLayout& layout, char empty);

}  // namespace raf::clock
