// config/rules.json through the one parser every service uses (raf/rules.hpp).
#include <gtest/gtest.h>

#include "raf/json_file.hpp"
#include "raf/rules.hpp"

namespace raf {
namespace {

Json shipped_document() {
  auto j = load_json_file(std::string(RAF_SOURCE_DIR) + "/config/rules.json");
  EXPECT_TRUE(j) << j.error().message;
  return *j;
}

TEST(Rules, ShippedRulesMeanWhatTheDocsSay) {
  auto loaded = load_rules(std::string(RAF_SOURCE_DIR) + "/config/rules.json");
  ASSERT_TRUE(loaded) << loaded.error().message;
  const Rules& r = *loaded;
  EXPECT_EQ(r.trial_duration_s, 600);
  EXPECT_EQ(r.spacing_s(1), 0);
  EXPECT_EQ(r.spacing_s(2), 60);
  EXPECT_EQ(r.spacing_s(3), 60);
  EXPECT_EQ(r.spacing_s(4), 0);  // a round the rules do not space
  EXPECT_EQ(r.machine_processing_delay_s, 30);
  EXPECT_EQ(r.parts_per_run, 4);
  EXPECT_EQ(r.incoming_part_ids, (std::vector<int>{40, 41, 42, 43}));
  EXPECT_EQ(r.type("R")->machine, "A");
  EXPECT_EQ(r.type("R")->becomes, "G");
  EXPECT_EQ(r.type("R")->max_points, 3);
  EXPECT_EQ(r.type("G")->color, "Green");
  EXPECT_FALSE(r.type("B")->machine);
  EXPECT_EQ(r.type("Q"), nullptr);
  EXPECT_EQ(r.draw.at(1).allowed, std::vector<std::string>{"B"});
  EXPECT_EQ(r.draw.at(3).required, (std::vector<std::string>{"R", "G"}));
  EXPECT_EQ(r.last_round(), 3);
  EXPECT_EQ(r.tie_break, (std::vector<TieBreak>{TieBreak::DeliveredPartsDesc, TieBreak::TimeAsc}));
  EXPECT_EQ(r.robot_protocol.port, 44832);
  EXPECT_EQ(r.robot_protocol.before_run_answer, "STOP");
  EXPECT_EQ(r.robot_protocol.unknown_answer, "ERR");
  EXPECT_EQ(r.robot_protocol.requests.size(), 6u);
  // The defaults in code are the shipped rules, so tools may start from them.
  EXPECT_EQ(r, Rules{});
}

TEST(Rules, BadRulesNameTheKey) {
  struct Case {
    std::string key;  // replaced at the top level ("" leaves the document)
    Json value;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"trial_duration_s", -1, "trial_duration_s: must be 1..86400, got -1"},
      {"trial_duration_s", 1e308, "trial_duration_s: must be 1..86400, got 1e+308"},
      {"trial_duration_s", "600", "trial_duration_s: expected a number, got string"},
      {"machine_processing_delay_s", "30", "machine_processing_delay_s: expected a number"},
      {"draw", Json::object(), "draw: needs the draw rule of each round"},
      {"draw", Json{{"99999999999", {{"allowed", {"B"}}, {"required", Json::array()}}}},
       "draw.99999999999: the key must be a round number"},
      {"draw", Json{{"2", {{"allowed", {"B"}}, {"required", {"G"}}}}},
       "draw.2.required: type G is required but not allowed"},
      {"draw", Json{{"x", {{"allowed", {"B"}}, {"required", Json::array()}}}},
       "draw.x: the key must be a round number"},
      {"draw", Json{{"1", {{"allowed", {"Q"}}, {"required", Json::array()}}}},
       "draw.1.allowed[0]: expected a part type of rules.types, got \"Q\""},
      {"draw", Json{{"1", {{"allowed", {"B"}}, {"required", Json::array()}, {"requird", {}}}}},
       "draw.1.requird: unknown key"},
      {"incoming_part_ids", Json{40, 41, 4294967337LL, 43},
       "incoming_part_ids[2]: expected a part id"},
      {"incoming_part_ids", Json{40, 41, 42.5, 43}, "incoming_part_ids[2]: expected a part id"},
      {"incoming_part_ids", Json{40, 41, 42}, "incoming_part_ids: needs one part id per"},
      {"incoming_part_ids", Json{40, 41, 41, 43}, "incoming_part_ids[2]: part id 41 is listed"},
      {"parts_per_run", 20, "parts_per_run: must be 1..16"},
      {"robot_protocol", Json{{"port", "44832"}}, "robot_protocol.port: expected an integer"},
      {"robot_protocol", Json{{"port", 4294967297LL}}, "robot_protocol.port: integer"},
      {"robot_protocol", Json{{"port", 44832}, {"colour", 1}}, "robot_protocol.colour: unknown"},
      {"run_start_spacing_s", Json{{"2", -5}}, "run_start_spacing_s.2: must be 0..3600, got -5"},
      // std::stoi used to throw out of the loader and end the referee.
      {"run_start_spacing_s", Json{{"99999999999", 60}},
       "run_start_spacing_s.99999999999: the key must be a round number"},
      {"tie_break", Json{"longest_name"}, "tie_break[0]: expected \"delivered_parts_desc\""},
      {"tie_break", Json{"time_asc", "time_asc"}, "tie_break[1]: listed twice"},
      {"types",
       Json{{"R",
             {{"name", "raw"},
              {"color", "Red"},
              {"next_machine", "A"},
              {"becomes", "P"},
              {"max_points", 3}}}},
       "types.R.becomes: not a part type: 'P'"},
      {"types",
       Json{{"RR",
             {{"name", "raw"},
              {"color", "Red"},
              {"next_machine", nullptr},
              {"becomes", nullptr},
              {"max_points", 1}}}},
       "types.RR: a part type is one letter"},
      {"placement_dwel_s", 1.0, "placement_dwel_s: unknown key"},
      {"schema", "raf.rules/2", "schema: expected \"raf.rules/1\""},
  };
  const Json base = shipped_document();
  for (const auto& c : cases) {
    Json j = base;
    j[c.key] = c.value;
    auto r = parse_rules(j, "rules.json");
    ASSERT_FALSE(r) << c.key << " = " << c.value.dump();
    EXPECT_EQ(r.error().message.rfind("rules.json: ", 0), 0u) << r.error().message;
    EXPECT_NE(r.error().message.find(c.expected), std::string::npos) << r.error().message;
  }
}

// Strict: a rule the file leaves out is an error, not a default.
TEST(Rules, EveryRuleIsRequired) {
  for (const char* key : {"trial_duration_s", "run_start_spacing_s", "machine_processing_delay_s",
                          "placement_dwell_s", "placement_still_mm", "parts_per_run", "types",
                          "draw", "tie_break", "robot_protocol"}) {
    Json j = shipped_document();
    j.erase(key);
    auto r = parse_rules(j);
    ASSERT_FALSE(r) << key;
    EXPECT_EQ(r.error().message, std::string("rules.json: ") + key + ": missing");
  }
}

TEST(Rules, ADrawnPartIsItsOwnWireForm) {
  const DrawnPart part{2, 41, "G"};
  const Json j = part;
  EXPECT_EQ(j, (Json{{"slot", 2}, {"id", 41}, {"type", "G"}}));
  EXPECT_EQ(j.get<DrawnPart>(), part);
}

}  // namespace
}  // namespace raf
