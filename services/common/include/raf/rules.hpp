// The competition's rules as data (config/rules.json), parsed once, strictly,
// for every service: the referee scores with them, the clock times and draws
// with them, raf-web shows the time left with them. A key the rules need is
// required, a value out of range or of the wrong type is an error naming the
// key, and a key nobody reads is an error too (a typo must not be a rule that
// silently does nothing).
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "raf/json_file.hpp"
#include "raf/result.hpp"

namespace raf {

// One part of a run's draw: which incoming slot holds which part, of which type.
struct DrawnPart {
  int slot = 0;      // incoming warehouse slot, 1..parts_per_run
  int id = 0;        // the part's marker id
  std::string type;  // a key of Rules::types ("R", "G", "B")
  bool operator==(const DrawnPart&) const = default;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(DrawnPart, slot, id, type)

struct PartType {
  std::string name;                    // "raw", "intermediate", "final"
  std::string color;                   // "Red", "Green", "Blue"
  std::optional<std::string> machine;  // machine type that processes it ("A", "B"); none: final
  std::optional<std::string> becomes;  // type after processing
  int max_points = 1;
  bool operator==(const PartType&) const = default;
};

// Which part types a round's draw may give, and which must appear at least once.
struct DrawRule {
  std::vector<std::string> allowed;   // e.g. {"B", "G"}
  std::vector<std::string> required;  // e.g. {"G"}
  bool operator==(const DrawRule&) const = default;
};

// How two runs of a round compare after the score (higher score always wins).
enum class TieBreak { DeliveredPartsDesc, TimeAsc };
const char* to_string(TieBreak rule);  // as in rules.json: "delivered_parts_desc", "time_asc"

// What a robot may ask over UDP, and how the clock answers.
struct RobotProtocolRules {
  std::uint16_t port = 44832;
  std::vector<std::string> requests{"IWP", "OWP", "MAP", "MBP", "CTL", "PING"};
  std::string before_run_answer = "STOP";
  std::string unknown_answer = "ERR";
  char empty_slot = 'X';
  std::size_t max_request_bytes = 64;
  bool operator==(const RobotProtocolRules&) const = default;
};

// The defaults are the shipped rules (Robot@Factory 4.0 rules v2.0), so that
// tests and tools can start from them; a rules file must still say them all.
struct Rules {
  double trial_duration_s = 600;
  std::map<int, double> run_start_spacing_s{{1, 0}, {2, 60}, {3, 60}};
  double machine_processing_delay_s = 30;
  // A part counts as placed after its centre stayed inside a zone, within
  // placement_still_mm of where it stopped, for this long: a part carried
  // through a zone never scores.
  double placement_dwell_s = 1.0;
  double placement_still_mm = 20.0;
  int parts_per_run = 4;
  std::vector<int> incoming_part_ids{40, 41, 42, 43};  // part id of slot 1..parts_per_run
  std::map<std::string, PartType> types{{"R", {"raw", "Red", "A", "G", 3}},
                                        {"G", {"intermediate", "Green", "B", "B", 2}},
                                        {"B", {"final", "Blue", std::nullopt, std::nullopt, 1}}};
  std::map<int, DrawRule> draw{
      {1, {{"B"}, {}}}, {2, {{"B", "G"}, {"G"}}}, {3, {{"B", "G", "R"}, {"R", "G"}}}};
  std::vector<TieBreak> tie_break{TieBreak::DeliveredPartsDesc, TieBreak::TimeAsc};
  RobotProtocolRules robot_protocol;

  const PartType* type(const std::string& letter) const;
  // Seconds that must pass between two run starts in a round (0: none).
  double spacing_s(int round) const;
  // The last round the rules know (the draw's rounds).
  int last_round() const;
  bool operator==(const Rules&) const = default;
};

// Parses a rules document; errors are "<where>: <key path>: <reason>".
Result<Rules> parse_rules(const Json& document, const std::string& where = "rules.json");
Result<Rules> load_rules(const std::filesystem::path& file);

}  // namespace raf
