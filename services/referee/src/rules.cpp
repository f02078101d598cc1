#include "raf/referee/rules.hpp"

#include <limits>

#include "raf/json_file.hpp"
#include "raf/parse.hpp"

namespace raf::referee {

const PartType* Rules::type(const std::string& letter) const {
  auto it = types.find(letter);
  return it == types.end() ? nullptr : &it->second;
}

double Rules::spacing_s(int round) const {
  auto it = run_start_spacing_s.find(round);
  return it == run_start_spacing_s.end() ? 0 : it->second;
}

namespace {

std::optional<std::string> optional_string(const JsonReader& r, const std::string& key) {
  if (!r.has(key) || r.json().at(key).is_null()) return std::nullopt;
  return r.string(key);
}

Rules parse_rules(const JsonReader& r) {
  Rules rules;
  rules.trial_duration_s = r.number_or("trial_duration_s", rules.trial_duration_s);
  rules.machine_processing_delay_s =
      r.number_or("machine_processing_delay_s", rules.machine_processing_delay_s);
  rules.placement_dwell_s = r.number_or("placement_dwell_s", rules.placement_dwell_s);
  rules.placement_still_mm = r.number_or("placement_still_mm", rules.placement_still_mm);
  if (rules.placement_dwell_s < 0) r.at("placement_dwell_s").fail("must be >= 0");
  if (rules.machine_processing_delay_s < 0) r.at("machine_processing_delay_s").fail("must be >= 0");
  if (r.has("run_start_spacing_s")) {
    const auto spacing = r.at("run_start_spacing_s");
    for (const auto& [key, value] : spacing.json().items()) {
      (void)value;
      const auto round = parse_int(key, 1, std::numeric_limits<int>::max());
      if (!round) spacing.at(key).fail("key must be a round number");
      rules.run_start_spacing_s[*round] = spacing.number(key);
    }
  }
  if (r.has("types")) {
    rules.types.clear();
    const auto types = r.at("types");
    for (const auto& [letter, value] : types.json().items()) {
      (void)value;
      const auto t = types.at(letter);
      PartType pt;
      pt.color = t.string("color");
      pt.machine = optional_string(t, "next_machine");
      pt.becomes = optional_string(t, "becomes");
      pt.max_points = t.integer_or("max_points", 1);
      rules.types[letter] = pt;
    }
  }
  return rules;
}

}  // namespace

Result<Rules> load_rules(const std::filesystem::path& file) {
  return parse_json_file<Rules>(file, parse_rules);
}

}  // namespace raf::referee
