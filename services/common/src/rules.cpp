#include "raf/rules.hpp"

#include <algorithm>
#include <limits>

#include "raf/json_range.hpp"
#include "raf/parse.hpp"

namespace raf {

namespace {

// Rounds are numbered from 1; the rules have three, a league may have more.
constexpr int kMaxRound = 1000;

int bounded_integer(const JsonReader& r, const std::string& key, int lo, int hi) {
  const int v = r.integer(key);
  if (v < lo || v > hi) r.at(key).fail("must be " + std::to_string(lo) + ".." + std::to_string(hi));
  return v;
}

int round_key(const JsonReader& parent, const std::string& key) {
  if (const auto round = parse_int(key, 1, kMaxRound)) return *round;
  parent.at(key).fail("the key must be a round number (1.." + std::to_string(kMaxRound) + ")");
}

std::optional<std::string> string_or_null(const JsonReader& r, const std::string& key) {
  const JsonReader v = r.at(key);
  if (v.json().is_null()) return std::nullopt;
  return v.as_string();
}

std::map<std::string, PartType> parse_types(const JsonReader& r) {
  if (!r.json().is_object() || r.json().empty()) r.fail("needs at least one part type");
  std::map<std::string, PartType> out;
  for (const auto& [letter, value] : r.json().items()) {
    (void)value;
    const JsonReader t = r.at(letter);
    if (letter.size() != 1) t.fail("a part type is one letter (the robots' protocol sends it)");
    t.only_keys({"name", "color", "next_machine", "becomes", "max_points"});
    PartType pt;
    pt.name = t.string("name");
    pt.color = t.string("color");
    pt.machine = string_or_null(t, "next_machine");
    pt.becomes = string_or_null(t, "becomes");
    pt.max_points = bounded_integer(t, "max_points", 0, 100);
    if (pt.machine.has_value() != pt.becomes.has_value())
      t.fail("next_machine and becomes are both set (a part that is processed) or both null");
    out[letter] = pt;
  }
  for (const auto& [letter, type] : out) {
    if (type.becomes && !out.count(*type.becomes))
      r.at(letter).at("becomes").fail("not a part type: '" + *type.becomes + "'");
  }
  return out;
}

std::vector<std::string> parse_letters(const JsonReader& r,
                                       const std::map<std::string, PartType>& types) {
  std::vector<std::string> out;
  for (std::size_t i = 0; i < r.size(); ++i) {
    const std::string t = r.at(i).as_string();
    if (!types.count(t)) r.at(i).fail("expected a part type of rules.types, got \"" + t + "\"");
    out.push_back(t);
  }
  return out;
}

std::map<int, DrawRule> parse_draw(const JsonReader& r, const Rules& rules) {
  if (!r.json().is_object() || r.json().empty())
    r.fail("needs the draw rule of each round, e.g. {\"1\": {\"allowed\": [\"B\"], ...}}");
  std::map<int, DrawRule> out;
  for (const auto& [key, value] : r.json().items()) {
    (void)value;
    const int round = round_key(r, key);
    const JsonReader rule = r.at(key);
    rule.only_keys({"allowed", "required"});
    DrawRule d;
    d.allowed = parse_letters(rule.at("allowed"), rules.types);
    d.required = parse_letters(rule.at("required"), rules.types);
    if (d.allowed.empty()) rule.at("allowed").fail("needs at least one type");
    for (const auto& t : d.required)
      if (std::find(d.allowed.begin(), d.allowed.end(), t) == d.allowed.end())
        rule.at("required").fail("type " + t + " is required but not allowed");
    if (static_cast<int>(d.required.size()) > rules.parts_per_run)
      rule.at("required").fail("more required types than parts_per_run");
    out[round] = d;
  }
  return out;
}

std::map<int, double> parse_spacing(const JsonReader& r) {
  if (!r.json().is_object()) r.fail("expected an object of round -> seconds");
  std::map<int, double> out;
  for (const auto& [key, value] : r.json().items()) {
    (void)value;
    out[round_key(r, key)] = bounded_number(r, key, 0, 3600);
  }
  return out;
}

std::vector<int> parse_part_ids(const JsonReader& r, int parts_per_run) {
  std::vector<int> out;
  for (std::size_t i = 0; i < r.size(); ++i) {
    const auto id = json_integer_in(r.at(i).json(), 0, std::numeric_limits<int>::max());
    if (!id) r.at(i).fail("expected a part id, an integer 0..2147483647");
    if (std::find(out.begin(), out.end(), static_cast<int>(*id)) != out.end())
      r.at(i).fail("part id " + std::to_string(*id) + " is listed twice");
    out.push_back(static_cast<int>(*id));
  }
  if (static_cast<int>(out.size()) != parts_per_run)
    r.fail("needs one part id per incoming slot (parts_per_run = " + std::to_string(parts_per_run) +
           ")");
  return out;
}

std::vector<TieBreak> parse_tie_break(const JsonReader& r) {
  std::vector<TieBreak> out;
  for (std::size_t i = 0; i < r.size(); ++i) {
    const std::string name = r.at(i).as_string();
    if (name == to_string(TieBreak::DeliveredPartsDesc)) {
      out.push_back(TieBreak::DeliveredPartsDesc);
    } else if (name == to_string(TieBreak::TimeAsc)) {
      out.push_back(TieBreak::TimeAsc);
    } else {
      r.at(i).fail("expected \"delivered_parts_desc\" or \"time_asc\"");
    }
    if (std::count(out.begin(), out.end(), out.back()) > 1) r.at(i).fail("listed twice");
  }
  return out;
}

RobotProtocolRules parse_robot_protocol(const JsonReader& r) {
  r.only_keys({"port", "requests", "empty_slot", "before_run_answer", "unknown_answer",
               "max_request_bytes"});
  RobotProtocolRules c;
  const int port = r.integer("port");
  if (port < 0 || port > 65535) r.at("port").fail("not a UDP port (0..65535)");
  c.port = static_cast<std::uint16_t>(port);
  const RobotProtocolRules known;
  c.requests.clear();
  const JsonReader requests = r.at("requests");
  for (std::size_t i = 0; i < requests.size(); ++i) {
    const std::string name = requests.at(i).as_string();
    if (std::find(known.requests.begin(), known.requests.end(), name) == known.requests.end())
      requests.at(i).fail("not a request of the robot protocol: \"" + name + "\"");
    c.requests.push_back(name);
  }
  c.before_run_answer = r.string("before_run_answer");
  c.unknown_answer = r.string("unknown_answer");
  const std::string empty = r.string("empty_slot");
  if (empty.size() != 1) r.at("empty_slot").fail("expected one character");
  c.empty_slot = empty[0];
  c.max_request_bytes = static_cast<std::size_t>(bounded_integer(r, "max_request_bytes", 4, 2048));
  return c;
}

Rules parse(const JsonReader& r) {
  r.only_keys({"schema", "source", "trial_duration_s", "run_start_spacing_s",
               "machine_processing_delay_s", "placement_dwell_s", "placement_still_mm",
               "parts_per_run", "incoming_part_ids", "types", "draw", "tie_break",
               "robot_protocol"});
  Rules rules;
  if (r.has("schema") && r.string("schema") != "raf.rules/1")
    r.at("schema").fail("expected \"raf.rules/1\"");
  rules.trial_duration_s = bounded_number(r, "trial_duration_s", 1, 86400);
  rules.run_start_spacing_s = parse_spacing(r.at("run_start_spacing_s"));
  rules.machine_processing_delay_s = bounded_number(r, "machine_processing_delay_s", 0, 3600);
  rules.placement_dwell_s = bounded_number(r, "placement_dwell_s", 0, 60);
  rules.placement_still_mm = bounded_number(r, "placement_still_mm", 0.1, 1000);
  // The wire contract carries at most 16 parts a run.
  rules.parts_per_run = bounded_integer(r, "parts_per_run", 1, 16);
  if (r.has("incoming_part_ids")) {
    rules.incoming_part_ids = parse_part_ids(r.at("incoming_part_ids"), rules.parts_per_run);
  } else if (static_cast<int>(rules.incoming_part_ids.size()) != rules.parts_per_run) {
    r.at("parts_per_run")
        .fail("the default incoming_part_ids (40..43) are 4: give incoming_part_ids");
  }
  rules.types = parse_types(r.at("types"));
  rules.draw = parse_draw(r.at("draw"), rules);
  rules.tie_break = parse_tie_break(r.at("tie_break"));
  rules.robot_protocol = parse_robot_protocol(r.at("robot_protocol"));
  return rules;
}

}  // namespace

const char* to_string(TieBreak rule) {
  switch (rule) {
    case TieBreak::DeliveredPartsDesc:
      return "delivered_parts_desc";
    case TieBreak::TimeAsc:
      return "time_asc";
  }
  return "?";
}

const PartType* Rules::type(const std::string& letter) const {
  auto it = types.find(letter);
  return it == types.end() ? nullptr : &it->second;
}

double Rules::spacing_s(int round) const {
  auto it = run_start_spacing_s.find(round);
  return it == run_start_spacing_s.end() ? 0 : it->second;
}

int Rules::last_round() const {
  return draw.empty() ? 3 : draw.rbegin()->first;
}

Result<Rules> parse_rules(const Json& document, const std::string& where) {
  return parse_json<Rules>(document, where, parse);
}

Result<Rules> load_rules(const std::filesystem::path& file) {
  return parse_json_file<Rules>(file, parse);
}

}  // namespace raf
