// The robots' UDP protocol, fed any datagram. Properties: the answer is
// never empty, is printable ASCII of at most 8 characters, and PING is
// always answered PONG.
#include <cstdint>
#include <string>

#include "fuzz_input.hpp"
#include "raf/clock/robot_protocol.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  raf::fuzz::Input in(data, size);
  raf::clock::RobotView view;
  const auto flags = in.byte();
  view.run_active = flags & 1;
  const bool truncated = flags & 2;
  view.seconds_left = in.in_range(-100, 1000);
  view.board = {"BGGR", "XXXB", "GXXX", "XXBX"};
  const raf::clock::RobotProtocolConfig config;
  const auto request = in.rest();
  const auto answer = raf::clock::answer_robot(request, view, config, truncated);
  if (answer.text.empty() || answer.text.size() > 8) raf::fuzz::broken("answer length");
  for (char c : answer.text)
    if (c < 0x20 || c > 0x7e) raf::fuzz::broken("answer is not printable ASCII");
  if (request == "PING" && !truncated && answer.text != "PONG") raf::fuzz::broken("PING != PONG");
  return 0;
}
