// The robots' protocol: every request's answer before and during a run,
// errors for anything else, and the board from the referee's part zones.
#include <gtest/gtest.h>

#include "raf/clock/robot_protocol.hpp"
#include "raf/field.hpp"

using namespace raf;
using namespace raf::clock;

namespace {

proto::PartState part(int id, const std::string& type, const std::string& zone) {
  proto::PartState p;
  p.id = id;
  p.type = type;
  p.zone = zone;
  return p;
}

RobotView running_view() {
  RobotView v;
  v.run_active = true;
  v.seconds_left = 504.6;
  v.board = {"BGGR", "BXXX", "XGXX", "XXBX"};
  return v;
}

}  // namespace

TEST(RobotProtocol, AnswersDuringARun) {
  const RobotProtocolConfig cfg;
  struct Case {
    std::string request;
    std::string answer;
    bool error;
  };
  const std::vector<Case> cases = {
      {"PING", "PONG", false},
      {"IWP", "BGGR", false},
      {"OWP", "BXXX", false},
      {"MAP", "XGXX", false},
      {"MBP", "XXBX", false},
      {"CTL", "T504", false},
      {"IWP\n", "BGGR", false},
      {"CTL\r\n", "T504", false},
      {" PING\0", "PONG", false},
      {"iwp", "ERR", true},
      {"", "ERR", true},
      {"HELLO", "ERR", true},
      {"IWPX", "ERR", true},
      {std::string("\xff\xfe\x00", 3), "ERR", true},
      {std::string(65, 'A'), "ERR", true},
  };
  for (const auto& c : cases) {
    auto a = answer_robot(c.request, running_view(), cfg);
    EXPECT_EQ(a.text, c.answer) << "request '" << c.request << "'";
    EXPECT_EQ(a.is_error(), c.error) << "request '" << c.request << "'";
  }
  EXPECT_EQ(answer_robot("IWP", running_view(), cfg, /*truncated=*/true).text, "ERR");
}

// rules.json's robot_protocol.requests is data: a request the rules do not
// list is answered like an unknown one.
TEST(RobotProtocol, ARequestTheRulesDoNotListIsUnknown) {
  RobotProtocolConfig cfg;
  cfg.requests = {"IWP", "PING"};
  EXPECT_EQ(answer_robot("IWP", running_view(), cfg).text, "BGGR");
  const auto ctl = answer_robot("CTL", running_view(), cfg);
  EXPECT_EQ(ctl.text, "ERR");
  EXPECT_TRUE(ctl.is_error());
  EXPECT_EQ(answer_robot("MAP", running_view(), cfg).text, "ERR");
}

TEST(RobotProtocol, BeforeTheRunEveryRequestButPingGetsStop) {
  RobotView v = running_view();
  v.run_active = false;
  const RobotProtocolConfig cfg;
  for (const char* r : {"IWP", "OWP", "MAP", "MBP", "CTL"})
    EXPECT_EQ(answer_robot(r, v, cfg).text, "STOP") << r;
  EXPECT_EQ(answer_robot("PING", v, cfg).text, "PONG");
  EXPECT_EQ(answer_robot("NOPE", v, cfg).text, "ERR");  // not a request at all: still an error
}

TEST(RobotProtocol, CtlIsWholeSecondsLeftRoundedDown) {
  struct Case {
    double left;
    const char* answer;
  };
  for (const Case& c : std::vector<Case>{
           {600, "T600"}, {599.99, "T599"}, {45.2, "T045"}, {0.4, "T000"}, {-3, "T000"}})
    EXPECT_EQ(ctl_answer(c.left), c.answer) << c.left;
}

TEST(RobotProtocol, TheBoardComesFromTheRefereesZonesInTheFieldsOrder) {
  auto field = load_field(std::string(RAF_SOURCE_DIR) + "/config/field.json");
  ASSERT_TRUE(field) << field.error().message;
  const SlotLayout layout = layout_from_field(*field);
  EXPECT_EQ(layout.outgoing, (std::vector<std::string>{"out1", "out2", "out3", "out4"}));
  EXPECT_EQ(layout.machine_a, (std::vector<std::string>{"A1_in", "A1_out", "A2_in", "A2_out"}));
  EXPECT_EQ(layout.machine_b, (std::vector<std::string>{"B1_in", "B1_out", "B2_in", "B2_out"}));
  const std::vector<proto::PartState> parts = {part(40, "B", "out3"), part(41, "G", "A1_out"),
                                               part(42, "R", "A2_in"), part(43, "B", "B2_out")};
  Board b = make_board("BGGR", &parts, layout, 'X');
  EXPECT_EQ(b.incoming, "BGGR");
  EXPECT_EQ(b.outgoing, "XXBX");
  EXPECT_EQ(b.machine_a, "XGRX");
  EXPECT_EQ(b.machine_b, "XXXB");
  Board none = make_board("BBBB", nullptr, layout, 'X');
  EXPECT_EQ(none.outgoing, "XXXX");
  EXPECT_EQ(none.machine_a, "XXXX");
}
